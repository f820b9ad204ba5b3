#!/usr/bin/env python3
"""Writes firefield-ros2's reference data with rosbags (an independent ROS 2 implementation).

    python3 -m pip install rosbags==0.11.9
    python3 services/lib/firefield-ros2/tests/data/ros2/make_cases.py

Writes, beside this script:
- hashes.json: {ROS type name: RIHS01 hash} from rosbags' `hash_rihs01`;
- hash_inputs.json: {ROS type name: the JSON text rosbags hashes}, captured from rosbags' own
  `json.dumps` call, so a mismatch in the Rust hash can be located;
- schemas.json: {ROS type name: ros2msg schema text} from rosbags' `generate_msgdef(..., 2)`;
- cases.json: {case name: {"type": ROS type, "file": "cases/NAME.cdr", "value": {...}}};
- cases/NAME.cdr: `serialize_cdr` of that value (little-endian, header 00 01 00 00).

Values are plain JSON: nested messages as objects with the .msg field names, uint8[] / int8[] /
float64[N] as lists of numbers. float32 values are chosen exactly representable.
"""

from __future__ import annotations

import dataclasses
import json
import struct
from pathlib import Path

import numpy as np
import rosbags.typesys.store as store_module
from rosbags.typesys import Stores, get_typestore

HERE = Path(__file__).resolve().parent
TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types

TYPES = [
    'builtin_interfaces/msg/Time',
    'builtin_interfaces/msg/Duration',
    'std_msgs/msg/Header',
    'std_msgs/msg/ColorRGBA',
    'geometry_msgs/msg/Point',
    'geometry_msgs/msg/Vector3',
    'geometry_msgs/msg/Quaternion',
    'geometry_msgs/msg/Pose',
    'geometry_msgs/msg/PoseStamped',
    'geometry_msgs/msg/Transform',
    'geometry_msgs/msg/TransformStamped',
    'sensor_msgs/msg/Image',
    'sensor_msgs/msg/CameraInfo',
    'sensor_msgs/msg/RegionOfInterest',
    'sensor_msgs/msg/PointCloud2',
    'sensor_msgs/msg/PointField',
    'sensor_msgs/msg/CompressedImage',
    'tf2_msgs/msg/TFMessage',
    'nav_msgs/msg/OccupancyGrid',
    'nav_msgs/msg/MapMetaData',
    'nav_msgs/msg/Path',
    'visualization_msgs/msg/Marker',
    'visualization_msgs/msg/MarkerArray',
    'visualization_msgs/msg/UVCoordinate',
    'visualization_msgs/msg/MeshFile',
]


def time(sec: int, nanosec: int):
    return T['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec)


def duration(sec: int, nanosec: int):
    return T['builtin_interfaces/msg/Duration'](sec=sec, nanosec=nanosec)


def header(frame_id: str, sec: int = 1_765_000_000, nanosec: int = 123_456_789):
    return T['std_msgs/msg/Header'](stamp=time(sec, nanosec), frame_id=frame_id)


def point(x: float, y: float, z: float):
    return T['geometry_msgs/msg/Point'](x=x, y=y, z=z)


def vector3(x: float, y: float, z: float):
    return T['geometry_msgs/msg/Vector3'](x=x, y=y, z=z)


def quaternion(x: float, y: float, z: float, w: float):
    return T['geometry_msgs/msg/Quaternion'](x=x, y=y, z=z, w=w)


def pose(x: float, y: float, z: float, qz: float = 0.0, qw: float = 1.0):
    return T['geometry_msgs/msg/Pose'](position=point(x, y, z), orientation=quaternion(0.0, 0.0, qz, qw))


def pose_stamped(frame_id: str, sec: int, x: float, y: float, qz: float, qw: float):
    return T['geometry_msgs/msg/PoseStamped'](header=header(frame_id, sec, 0), pose=pose(x, y, 0.0, qz, qw))


def color(r: float, g: float, b: float, a: float):
    return T['std_msgs/msg/ColorRGBA'](r=r, g=g, b=b, a=a)


def u8(values) -> np.ndarray:
    return np.array(values, dtype=np.uint8)


def compressed_image(frame_id: str = '', fmt: str = '', data=()):
    return T['sensor_msgs/msg/CompressedImage'](header=header(frame_id, 0, 0), format=fmt, data=u8(list(data)))


def marker(**kw):
    fields = {
        'header': header('map'),
        'ns': '',
        'id': 0,
        'type': 0,
        'action': 0,
        'pose': pose(0.0, 0.0, 0.0),
        'scale': vector3(1.0, 1.0, 1.0),
        'color': color(1.0, 1.0, 1.0, 1.0),
        'lifetime': duration(0, 0),
        'frame_locked': False,
        'points': [],
        'colors': [],
        'texture_resource': '',
        'texture': compressed_image(),
        'uv_coordinates': [],
        'text': '',
        'mesh_resource': '',
        'mesh_file': T['visualization_msgs/msg/MeshFile'](filename='', data=u8([])),
        'mesh_use_embedded_materials': False,
    }
    fields.update(kw)
    return T['visualization_msgs/msg/Marker'](**fields)


def cases() -> dict[str, tuple[str, object]]:
    image_32 = np.array([i * 0.5 - 2.0 for i in range(12)], dtype='<f4').tobytes()
    image_16 = np.array([0, 1, 255, 256, 4095, 65535], dtype='<u2').tobytes()
    cloud = b''.join(
        struct.pack('<4f', x, y, z, i)
        for x, y, z, i in [(1.0, 2.0, 3.0, 0.5), (-1.5, 0.25, 4.0, 1.0), (0.0, -8.0, 0.125, 0.75)]
    )
    field = T['sensor_msgs/msg/PointField']
    return {
        'image_32fc1': (
            'sensor_msgs/msg/Image',
            T['sensor_msgs/msg/Image'](
                header=header('thermal_optical'),
                height=3,
                width=4,
                encoding='32FC1',
                is_bigendian=0,
                step=16,
                data=u8(list(image_32)),
            ),
        ),
        'image_16uc1': (
            'sensor_msgs/msg/Image',
            T['sensor_msgs/msg/Image'](
                header=header('depth_optical', 17, 5),
                height=2,
                width=3,
                encoding='16UC1',
                is_bigendian=0,
                step=6,
                data=u8(list(image_16)),
            ),
        ),
        'camera_info_plumb_bob': (
            'sensor_msgs/msg/CameraInfo',
            T['sensor_msgs/msg/CameraInfo'](
                header=header('thermal_optical'),
                height=512,
                width=640,
                distortion_model='plumb_bob',
                d=np.array([-0.25, 0.125, 0.001, -0.002, 0.0]),
                k=np.array([500.0, 0.0, 320.5, 0.0, 501.25, 256.5, 0.0, 0.0, 1.0]),
                r=np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
                p=np.array([500.0, 0.0, 320.5, 0.0, 0.0, 501.25, 256.5, 0.0, 0.0, 0.0, 1.0, 0.0]),
                binning_x=1,
                binning_y=2,
                roi=T['sensor_msgs/msg/RegionOfInterest'](
                    x_offset=8, y_offset=4, height=500, width=620, do_rectify=True
                ),
            ),
        ),
        'point_cloud2_xyzi': (
            'sensor_msgs/msg/PointCloud2',
            T['sensor_msgs/msg/PointCloud2'](
                header=header('lidar'),
                height=1,
                width=3,
                fields=[
                    field(name='x', offset=0, datatype=7, count=1),
                    field(name='y', offset=4, datatype=7, count=1),
                    field(name='z', offset=8, datatype=7, count=1),
                    field(name='intensity', offset=12, datatype=7, count=1),
                ],
                is_bigendian=False,
                point_step=16,
                row_step=48,
                data=u8(list(cloud)),
                is_dense=True,
            ),
        ),
        'compressed_image_png': (
            'sensor_msgs/msg/CompressedImage',
            compressed_image('camera_optical', 'png', b'\x89PNG\r\n\x1a\n\x00'),
        ),
        'tf_two_transforms': (
            'tf2_msgs/msg/TFMessage',
            T['tf2_msgs/msg/TFMessage'](
                transforms=[
                    T['geometry_msgs/msg/TransformStamped'](
                        header=header('map'),
                        child_frame_id='odom',
                        transform=T['geometry_msgs/msg/Transform'](
                            translation=vector3(1.0, -2.5, 0.0),
                            rotation=quaternion(0.0, 0.0, 0.6, 0.8),
                        ),
                    ),
                    T['geometry_msgs/msg/TransformStamped'](
                        header=header('odom', 1_765_000_001, 7),
                        child_frame_id='base_link',
                        transform=T['geometry_msgs/msg/Transform'](
                            translation=vector3(0.125, 0.0, 0.25),
                            rotation=quaternion(0.0, 0.0, 0.0, 1.0),
                        ),
                    ),
                ]
            ),
        ),
        'pose_stamped': (
            'geometry_msgs/msg/PoseStamped',
            T['geometry_msgs/msg/PoseStamped'](header=header('map'), pose=pose(3.5, -1.25, 0.5, 0.6, 0.8)),
        ),
        'occupancy_grid_3x2': (
            'nav_msgs/msg/OccupancyGrid',
            T['nav_msgs/msg/OccupancyGrid'](
                header=header('map'),
                info=T['nav_msgs/msg/MapMetaData'](
                    map_load_time=time(1_764_999_000, 0),
                    resolution=0.05,
                    width=3,
                    height=2,
                    origin=pose(-10.0, -5.0, 0.0),
                ),
                data=np.array([-1, 0, 100, 50, -1, 100], dtype=np.int8),
            ),
        ),
        'path_two_poses': (
            'nav_msgs/msg/Path',
            T['nav_msgs/msg/Path'](
                header=header('map'),
                poses=[
                    pose_stamped('map', 1_765_000_000, 0.0, 0.0, 0.0, 1.0),
                    pose_stamped('map', 1_765_000_002, 1.5, 2.0, 0.6, 0.8),
                ],
            ),
        ),
        'marker_array_three': (
            'visualization_msgs/msg/MarkerArray',
            T['visualization_msgs/msg/MarkerArray'](
                markers=[
                    marker(
                        ns='fires',
                        id=1,
                        type=3,
                        action=0,
                        pose=pose(2.0, 3.0, 0.5),
                        scale=vector3(0.5, 0.5, 1.0),
                        color=color(1.0, 0.25, 0.0, 0.75),
                        lifetime=duration(2, 500_000_000),
                    ),
                    marker(
                        ns='path',
                        id=2,
                        type=4,
                        action=0,
                        scale=vector3(0.05, 0.0, 0.0),
                        color=color(0.0, 1.0, 0.0, 1.0),
                        frame_locked=True,
                        points=[point(0.0, 0.0, 0.0), point(1.0, 0.5, 0.0), point(2.0, 2.0, 0.0)],
                        colors=[color(0.0, 1.0, 0.0, 1.0), color(0.0, 0.5, 0.5, 1.0), color(0.0, 0.0, 1.0, 1.0)],
                    ),
                    marker(
                        ns='labels',
                        id=3,
                        type=9,
                        action=0,
                        pose=pose(2.0, 3.0, 1.5),
                        scale=vector3(0.0, 0.0, 0.3),
                        text='fire 1: 850 K',
                    ),
                ]
            ),
        ),
        'marker_textured_mesh': (
            'visualization_msgs/msg/Marker',
            marker(
                ns='robot',
                id=7,
                type=10,
                action=2,
                points=[point(0.0, 0.0, 0.0)],
                texture_resource='embedded://texture',
                texture=compressed_image('', 'png', b'\x89PNG'),
                uv_coordinates=[T['visualization_msgs/msg/UVCoordinate'](u=0.25, v=0.75)],
                mesh_resource='embedded://mesh',
                mesh_file=T['visualization_msgs/msg/MeshFile'](filename='robot.stl', data=u8([1, 2, 3, 4, 5])),
                mesh_use_embedded_materials=True,
            ),
        ),
    }


def to_json(value):
    """A rosbags message (a dataclass) as plain JSON values."""
    if dataclasses.is_dataclass(value):
        return {
            f.name: to_json(getattr(value, f.name))
            for f in dataclasses.fields(value)
            if not f.name.startswith('__')
        }
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, list):
        return [to_json(v) for v in value]
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    return value


def pretty(value, indent: str = '') -> str:
    """JSON with objects one key a line and lists of numbers on one line."""
    inner = indent + '  '
    if isinstance(value, dict) and value:
        items = [f'{inner}{json.dumps(k)}: {pretty(v, inner)}' for k, v in value.items()]
        return '{\n' + ',\n'.join(items) + '\n' + indent + '}'
    if isinstance(value, list) and any(isinstance(v, (dict, list)) for v in value):
        items = [f'{inner}{pretty(v, inner)}' for v in value]
        return '[\n' + ',\n'.join(items) + '\n' + indent + ']'
    return json.dumps(value)


def hash_inputs() -> dict[str, str]:
    """The JSON text rosbags' hash_rihs01 hashes, captured from its own json.dumps call."""
    captured: list[str] = []
    real_dumps = store_module.json.dumps

    class CapturingJson:
        @staticmethod
        def dumps(obj, *args, **kwargs):
            text = real_dumps(obj, *args, **kwargs)
            captured.append(text)
            return text

    store_module.json = CapturingJson
    try:
        out = {}
        for name in TYPES:
            captured.clear()
            TS.hash_rihs01(name)
            assert len(captured) == 1
            out[name] = captured[0]
        return out
    finally:
        store_module.json = json


def main() -> None:
    (HERE / 'hashes.json').write_text(
        json.dumps({name: TS.hash_rihs01(name) for name in TYPES}, indent=2) + '\n'
    )
    (HERE / 'hash_inputs.json').write_text(json.dumps(hash_inputs(), indent=2) + '\n')
    (HERE / 'schemas.json').write_text(
        json.dumps({name: TS.generate_msgdef(name, ros_version=2)[0] for name in TYPES}, indent=2) + '\n'
    )
    (HERE / 'cases').mkdir(exist_ok=True)
    index = {}
    for case, (typename, message) in cases().items():
        data = bytes(TS.serialize_cdr(message, typename))
        back = TS.deserialize_cdr(data, typename)
        assert TS.serialize_cdr(back, typename) == data
        path = f'cases/{case}.cdr'
        (HERE / path).write_bytes(data)
        index[case] = {'type': typename, 'file': path, 'value': to_json(message)}
    (HERE / 'cases.json').write_text(pretty(index) + '\n')


if __name__ == '__main__':
    main()
