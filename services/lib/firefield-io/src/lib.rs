//! File formats of firefield: PLY point clouds ([`ply`]), NumPy `.npy` arrays ([`npy`]), ROS
//! `camera_info` YAML ([`camera_info`]) and 16-bit single-channel PNG images ([`image`]).
//!
//! Every format has a pure `parse_*` / `decode_*` over bytes or text, returning that format's
//! typed error, and a thin `read_*` over a path returning [`IoError`], whose message starts with
//! the path. Parsers never panic on hostile input and never allocate from a header count more
//! than the bytes present can hold.

pub mod camera_info;
pub mod error;
pub mod image;
pub mod npy;
pub mod ply;

pub use camera_info::{CameraInfoError, parse_camera_info, read_camera_info};
pub use error::IoError;
pub use image::{Gray16, ImageError, decode_png_u16, encode_png_u16, read_png_u16, write_png_u16};
pub use npy::{
    NpyArray, NpyData, NpyElement, NpyError, encode_npy, parse_npy, read_npy, write_npy,
};
pub use ply::{
    PlyCloud, PlyError, PlyFormat, Precision, encode_ply, parse_ply, read_ply, write_ply,
};
