#!/usr/bin/env python3
"""Writes tests/data/ros2bag/spot_fire/ (a rosbag2 bag in MCAP storage, zstd chunks) with
rosbags, an independent ROS 2 implementation, as `ros2 bag record -s mcap` would have recorded
a Spot in front of a burning wall:

    python3 -m pip install rosbags==0.11.9
    python3 tests/data/ros2bag/make_bag.py

The scene (map frame, metres): the robot's body at (-3, 0), facing +x; a wall across x = 0
from y = -3 to y = 3, 2 m high; on it a fire, a hot disc around (0, 0, 0.7). The thermal and
the depth camera are mounted 0.3 m ahead of the body at 0.5 m height (the depth camera 5 cm to
the left), optical frames; the LiDAR at 0.6 m. Topics, with firefield's default names:

- /tf_static: body -> thermal_optical, depth_optical, lidar (once, at the start);
- /tf: map -> body at 20 Hz;
- /firefield/thermal/camera_info, /firefield/depth/camera_info: 80 x 60 plumb_bob, with every
  image;
- /firefield/thermal/image: 32FC1, kelvin (295 K, the fire 900 K), 5 Hz;
- /firefield/depth/image: 16UC1, millimetres (the wall at 2.7 m), 5 Hz, with the thermal one;
- /firefield/lidar/points: the wall and the floor, x/y/z FLOAT32 plus an intensity field, 2 Hz;
- /goal_pose: once, (3, 0) in the map frame, after 0.5 s;
- and, to be dropped and counted: one depth image whose step lies (bad_image), one thermal
  image whose CDR is cut short (undecodable_cdr), one /chatter std_msgs/String (not an input).

Writes manifest.json beside it: per topic the message count, and the drops expected.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_typestore

HERE = Path(__file__).resolve().parent
OUT = HERE / 'spot_fire'
TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types

T0 = 1_767_225_600_000_000_000  # 2026-01-01T00:00:00Z
W, H = 80, 60
FX = FY = 60.0
CX, CY = 39.5, 29.5
WALL_DEPTH_MM = 2700


def stamp(ns: int):
    return T['builtin_interfaces/msg/Time'](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def header(ns: int, frame: str):
    return T['std_msgs/msg/Header'](stamp=stamp(ns), frame_id=frame)


def transform(ns: int, parent: str, child: str, xyz, q):
    return T['geometry_msgs/msg/TransformStamped'](
        header=header(ns, parent),
        child_frame_id=child,
        transform=T['geometry_msgs/msg/Transform'](
            translation=T['geometry_msgs/msg/Vector3'](x=xyz[0], y=xyz[1], z=xyz[2]),
            rotation=T['geometry_msgs/msg/Quaternion'](x=q[0], y=q[1], z=q[2], w=q[3]),
        ),
    )


# body (x forward, y left, z up) from optical (z forward, x right, y down).
OPTICAL = (-0.5, 0.5, -0.5, 0.5)
IDENTITY = (0.0, 0.0, 0.0, 1.0)


def camera_info(ns: int, frame: str):
    return T['sensor_msgs/msg/CameraInfo'](
        header=header(ns, frame),
        height=H,
        width=W,
        distortion_model='plumb_bob',
        d=np.zeros(5, dtype=np.float64),
        k=np.array([FX, 0, CX, 0, FY, CY, 0, 0, 1], dtype=np.float64),
        r=np.array([1, 0, 0, 0, 1, 0, 0, 0, 1], dtype=np.float64),
        p=np.array([FX, 0, CX, 0, 0, FY, CY, 0, 0, 0, 1, 0], dtype=np.float64),
        binning_x=0,
        binning_y=0,
        roi=T['sensor_msgs/msg/RegionOfInterest'](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        ),
    )


def thermal_image(ns: int):
    v, u = np.mgrid[0:H, 0:W]
    # The fire's centre at (0, 0, 0.7) seen from the camera at (-2.7 ahead, 0, 0.5).
    fu = CX + FX * 0.0 / 2.7
    fv = CY - FY * (0.7 - 0.5) / 2.7
    kelvin = np.where((u - fu) ** 2 + (v - fv) ** 2 <= 10.0**2, 900.0, 295.0).astype('<f4')
    return T['sensor_msgs/msg/Image'](
        header=header(ns, 'thermal_optical'),
        height=H,
        width=W,
        encoding='32FC1',
        is_bigendian=0,
        step=W * 4,
        data=np.frombuffer(kelvin.tobytes(), dtype=np.uint8),
    )


def depth_image(ns: int, step: int = W * 2):
    mm = np.full((H, W), WALL_DEPTH_MM, dtype='<u2')
    return T['sensor_msgs/msg/Image'](
        header=header(ns, 'depth_optical'),
        height=H,
        width=W,
        encoding='16UC1',
        is_bigendian=0,
        step=step,
        data=np.frombuffer(mm.tobytes(), dtype=np.uint8),
    )


def lidar(ns: int):
    points = []
    # The wall, 2.7 m ahead of the camera, 3 m ahead of the body: x = 3 in the lidar frame.
    for y in np.arange(-3.0, 3.0001, 0.05):
        for z in np.arange(0.0, 2.0001, 0.1):
            points.append((3.0, y, z - 0.6, 1.0))
    # The floor around the robot, from x = -2 to just before the wall.
    for x in np.arange(-2.0, 2.9, 0.2):
        for y in np.arange(-4.0, 4.0001, 0.2):
            points.append((x, y, -0.6, 0.5))
    data = np.array(points, dtype='<f4')
    fields = [
        T['sensor_msgs/msg/PointField'](name=name, offset=4 * i, datatype=7, count=1)
        for i, name in enumerate(['x', 'y', 'z', 'intensity'])
    ]
    return T['sensor_msgs/msg/PointCloud2'](
        header=header(ns, 'lidar'),
        height=1,
        width=len(points),
        fields=fields,
        is_bigendian=False,
        point_step=16,
        row_step=16 * len(points),
        data=np.frombuffer(data.tobytes(), dtype=np.uint8),
        is_dense=True,
    )


def main() -> None:
    if OUT.exists():
        shutil.rmtree(OUT)
    counts: dict[str, int] = {}
    bag = Writer(OUT, version=9, storage_plugin=StoragePlugin.MCAP)
    bag.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with bag:
        conns = {}

        def conn(topic: str, msgtype: str):
            if topic not in conns:
                conns[topic] = bag.add_connection(topic, msgtype, typestore=TS)
            return conns[topic]

        def write(ns: int, topic: str, msgtype: str, msg=None, raw: bytes | None = None):
            data = raw if raw is not None else TS.serialize_cdr(msg, msgtype)
            bag.write(conn(topic, msgtype), ns, data)
            counts[topic] = counts.get(topic, 0) + 1

        tf_static = T['tf2_msgs/msg/TFMessage'](
            transforms=[
                transform(T0, 'body', 'thermal_optical', (0.3, 0.0, 0.5), OPTICAL),
                transform(T0, 'body', 'depth_optical', (0.3, 0.05, 0.5), OPTICAL),
                transform(T0, 'body', 'lidar', (0.0, 0.0, 0.6), IDENTITY),
            ]
        )
        write(T0, '/tf_static', 'tf2_msgs/msg/TFMessage', tf_static)
        write(T0 + 1_000, '/chatter', 'std_msgs/msg/String', T['std_msgs/msg/String'](data='hi'))
        end = T0 + 2_500_000_000
        events = []
        for ns in range(T0, end, 50_000_000):
            events.append((ns, 0, 'tf'))
        for ns in range(T0 + 100_000_000, end - 100_000_000, 200_000_000):
            events.append((ns, 1, 'frames'))
        for ns in range(T0 + 150_000_000, end, 500_000_000):
            events.append((ns, 2, 'lidar'))
        events.append((T0 + 500_000_000, 3, 'goal'))
        events.sort()
        frames = 0
        for ns, _, what in events:
            # Received 10 ms after the stamp.
            rx = ns + 10_000_000
            if what == 'tf':
                tf = T['tf2_msgs/msg/TFMessage'](
                    transforms=[transform(ns, 'map', 'body', (-3.0, 0.0, 0.0), IDENTITY)]
                )
                write(rx, '/tf', 'tf2_msgs/msg/TFMessage', tf)
            elif what == 'frames':
                frames += 1
                write(rx, '/firefield/thermal/camera_info', 'sensor_msgs/msg/CameraInfo',
                      camera_info(ns, 'thermal_optical'))
                write(rx, '/firefield/depth/camera_info', 'sensor_msgs/msg/CameraInfo',
                      camera_info(ns, 'depth_optical'))
                thermal = TS.serialize_cdr(thermal_image(ns), 'sensor_msgs/msg/Image')
                if frames == 3:
                    # Cut short: undecodable.
                    write(rx, '/firefield/thermal/image', 'sensor_msgs/msg/Image',
                          raw=thermal[: len(thermal) // 2])
                else:
                    write(rx, '/firefield/thermal/image', 'sensor_msgs/msg/Image', raw=thermal)
                # Frame 5's depth image says its rows are longer than they are.
                step = W * 2 + 8 if frames == 5 else W * 2
                write(rx + 1_000_000, '/firefield/depth/image', 'sensor_msgs/msg/Image',
                      depth_image(ns, step))
            elif what == 'lidar':
                write(rx, '/firefield/lidar/points', 'sensor_msgs/msg/PointCloud2', lidar(ns))
            elif what == 'goal':
                goal = T['geometry_msgs/msg/PoseStamped'](
                    header=header(ns, 'map'),
                    pose=T['geometry_msgs/msg/Pose'](
                        position=T['geometry_msgs/msg/Point'](x=3.0, y=0.0, z=0.0),
                        orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
                    ),
                )
                write(rx, '/goal_pose', 'geometry_msgs/msg/PoseStamped', goal)
    manifest = {
        'file': 'spot_fire/spot_fire.mcap',
        'messages': counts,
        'frames': frames,
        'dropped': {'undecodable_cdr': 1, 'bad_image': 1},
        'goal': [3.0, 0.0],
        'fire': [0.0, 0.0, 0.7],
        'robot': [-3.0, 0.0],
    }
    (HERE / 'manifest.json').write_text(json.dumps(manifest, indent=2, sort_keys=True) + '\n')


if __name__ == '__main__':
    main()
