//! ROS camera_info YAML.

// Tests: a failed unwrap is a failed test, and values are compared bit-exactly on purpose.
#![allow(clippy::unwrap_used, clippy::float_cmp)]

use std::fmt::Write as _;
use std::path::Path;

use firefield_core::camera::PlumbBob;
use firefield_io::IoError;
use firefield_io::camera_info::{CameraInfoError, parse_camera_info, read_camera_info};

fn yaml(model: Option<&str>, coefficients: Option<(usize, usize, &str)>) -> String {
    let mut text = "image_width: 640\nimage_height: 480\ncamera_name: depth\ncamera_matrix:\n  \
                    rows: 3\n  cols: 3\n  data: [500, 0, 319.5, 0, 501.5, 239.5, 0, 0, 1]\n"
        .to_owned();
    if let Some(model) = model {
        writeln!(text, "distortion_model: {model}").unwrap();
    }
    if let Some((rows, cols, data)) = coefficients {
        write!(
            text,
            "distortion_coefficients:\n  rows: {rows}\n  cols: {cols}\n  data: [{data}]\n"
        )
        .unwrap();
    }
    text
}

#[test]
fn reads_the_conformance_file() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../tests/data/conformance/frame1_thermal_camera_info.yaml");
    let camera = read_camera_info(&path).unwrap();
    assert_eq!((camera.width(), camera.height()), (160, 120));
    assert_eq!(
        (camera.fx(), camera.fy(), camera.cx(), camera.cy()),
        (144.0, 144.0, 79.5, 59.5)
    );
    assert_eq!(
        camera.distortion(),
        PlumbBob {
            k1: -0.18,
            k2: 0.04,
            p1: 0.001,
            p2: -0.0007,
            k3: 0.0
        }
    );
}

#[test]
fn integer_matrix_entries_and_four_coefficients() {
    let camera = parse_camera_info(&yaml(
        Some("plumb_bob"),
        Some((1, 4, "0.1, -0.2, 0.003, 0.004")),
    ))
    .unwrap();
    assert_eq!(
        (camera.fx(), camera.fy(), camera.cx(), camera.cy()),
        (500.0, 501.5, 319.5, 239.5)
    );
    assert_eq!(
        camera.distortion(),
        PlumbBob {
            k1: 0.1,
            k2: -0.2,
            p1: 0.003,
            p2: 0.004,
            k3: 0.0
        }
    );
    let radtan = parse_camera_info(&yaml(
        Some("radtan"),
        Some((1, 4, "0.1, -0.2, 0.003, 0.004")),
    ));
    assert_eq!(radtan.unwrap().distortion(), camera.distortion());
}

#[test]
fn no_distortion() {
    for text in [
        yaml(None, None),
        yaml(Some("none"), None),
        yaml(Some("''"), Some((1, 0, ""))),
        yaml(Some("none"), Some((1, 5, "0, 0, 0, 0, 0"))),
    ] {
        assert_eq!(
            parse_camera_info(&text).unwrap().distortion(),
            PlumbBob::default(),
            "{text}"
        );
    }
    // Coefficients without a model are plumb_bob, ROS's default.
    let camera = parse_camera_info(&yaml(None, Some((1, 5, "0.5, 0, 0, 0, 0.25")))).unwrap();
    assert_eq!(camera.distortion().k3, 0.25);
    assert!(matches!(
        parse_camera_info(&yaml(Some("none"), Some((1, 5, "0.1, 0, 0, 0, 0")))).unwrap_err(),
        CameraInfoError::UnsupportedModel { .. }
    ));
}

#[test]
fn rational_polynomial_only_when_it_is_plumb_bob() {
    let camera = parse_camera_info(&yaml(
        Some("rational_polynomial"),
        Some((1, 8, "0.1, 0.2, 0.3, 0.4, 0.5, 0, 0, 0")),
    ))
    .unwrap();
    assert_eq!(
        camera.distortion(),
        PlumbBob {
            k1: 0.1,
            k2: 0.2,
            p1: 0.3,
            p2: 0.4,
            k3: 0.5
        }
    );
    let error = parse_camera_info(&yaml(
        Some("rational_polynomial"),
        Some((1, 8, "0.1, 0.2, 0.3, 0.4, 0.5, 0, 0.01, 0")),
    ))
    .unwrap_err();
    assert_eq!(
        error.to_string(),
        "distortion model `rational_polynomial` is not supported: only plumb_bob is supported, \
         and k4..k6 are not all zero"
    );
    assert!(matches!(
        parse_camera_info(&yaml(Some("rational_polynomial"), Some((1, 3, "0, 0, 0")))).unwrap_err(),
        CameraInfoError::CoefficientCount { found: 3, .. }
    ));
}

#[test]
fn errors() {
    let err = |text: &str| parse_camera_info(text).unwrap_err();
    assert_eq!(
        err(&yaml(Some("equidistant"), Some((1, 4, "0, 0, 0, 0")))).to_string(),
        "distortion model `equidistant` is not supported: only plumb_bob (k1 k2 p1 p2 k3) is supported"
    );
    assert_eq!(
        err(&yaml(Some("plumb_bob"), Some((1, 3, "0, 0, 0")))).to_string(),
        "distortion model `plumb_bob` needs 4 or 5 coefficients, found 3"
    );
    assert_eq!(
        err(&yaml(Some("plumb_bob"), Some((1, 5, "0, 0, 0, 0")))),
        CameraInfoError::MatrixShape {
            name: "distortion_coefficients",
            rows: 1,
            cols: 5,
            len: 4
        }
    );
    let text = yaml(None, None).replace("rows: 3\n  cols: 3", "rows: 3\n  cols: 4");
    assert_eq!(
        err(&text).to_string(),
        "camera_matrix says 3x4 but its data holds 9 values"
    );
    let text = yaml(None, None)
        .replace("rows: 3\n  cols: 3", "rows: 2\n  cols: 2")
        .replace("500, 0, 319.5, 0, 501.5, 239.5, 0, 0, 1", "1, 0, 0, 1");
    assert_eq!(
        err(&text),
        CameraInfoError::NotThreeByThree { rows: 2, cols: 2 }
    );
    let text = yaml(None, None).replace("0, 0, 1]", "0, 1, 1]");
    assert!(matches!(err(&text), CameraInfoError::NotIntrinsic(_)));
    let text = yaml(None, None).replace("500,", "-500,");
    assert!(
        matches!(err(&text), CameraInfoError::Camera(_)),
        "{}",
        err(&text)
    );
    let text = yaml(None, None).replace("image_width: 640", "image_width: 0");
    assert!(matches!(err(&text), CameraInfoError::Camera(_)));
    let text = yaml(None, None).replace("image_height: 480\n", "");
    let error = err(&text);
    assert!(
        matches!(&error, CameraInfoError::Yaml(m) if m.contains("image_height")),
        "{error}"
    );
    assert!(!error.to_string().contains('\n'));
    assert!(matches!(err("[1, 2"), CameraInfoError::Yaml(_)));
    assert!(matches!(
        err(&yaml(None, None).replace("319.5", "abc")),
        CameraInfoError::Yaml(_)
    ));
}

#[test]
fn file_errors_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("thermal.yaml");
    std::fs::write(&path, yaml(Some("fisheye"), Some((1, 4, "0, 0, 0, 0")))).unwrap();
    let error = read_camera_info(&path).unwrap_err();
    assert!(matches!(error, IoError::CameraInfo { .. }));
    assert!(
        error
            .to_string()
            .starts_with(&format!("{}: distortion model `fisheye`", path.display()))
    );
    std::fs::write(&path, b"\xff\xfe").unwrap();
    assert!(matches!(
        read_camera_info(&path).unwrap_err(),
        IoError::CameraInfo { .. }
    ));
}
