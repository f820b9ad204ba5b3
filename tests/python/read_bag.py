#!/usr/bin/env python3
"""Reads a rosbag2 MCAP file with two independent readers and prints what they saw, as JSON.

    python3 tests/python/read_bag.py BAG.mcap

- rosbags (`rosbags.rosbag2.Reader`, its own Jazzy type store): the bag's metadata (from the
  file's `rosbag2` metadata record or its summary), its topics, types, counts and offered QoS,
  and every message deserialized;
- mcap-ros2-support (`mcap_ros2.reader.read_ros2_messages`): every message decoded with the
  ros2msg schema embedded in the file, which checks the schema text itself;
- the mcap reader (`mcap.reader`): the header's profile, each channel's `topic_type_hash`, and
  the `rosbag2` metadata record's `serialized_metadata` parsed as YAML (what `ros2 bag info`
  reads of a bag that is a single file).

Needs `pip install rosbags==0.11.9 mcap-ros2-support==0.6.0` (what .ci/run installs).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from ruamel.yaml import YAML
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore


def brief(msgtype: str, msg) -> dict:
    if msgtype == 'nav_msgs/msg/OccupancyGrid':
        return {
            'frame_id': msg.header.frame_id,
            'width': int(msg.info.width),
            'height': int(msg.info.height),
            'resolution': float(msg.info.resolution),
            'cells': len(msg.data),
            'max': int(max(msg.data)) if len(msg.data) else None,
        }
    if msgtype == 'nav_msgs/msg/Path':
        poses = [[float(p.pose.position.x), float(p.pose.position.y)] for p in msg.poses]
        return {'frame_id': msg.header.frame_id, 'poses': len(poses), 'last': poses[-1] if poses else None}
    if msgtype == 'visualization_msgs/msg/MarkerArray':
        return {'markers': len(msg.markers), 'types': sorted({int(m.type) for m in msg.markers})}
    return {}


def main() -> None:
    path = Path(sys.argv[1])
    store = get_typestore(Stores.ROS2_JAZZY)
    out: dict = {'rosbags': {}, 'mcap_ros2': {}}
    with Reader(path) as reader:
        out['message_count'] = reader.message_count
        for conn in reader.connections:
            qos = conn.ext.offered_qos_profiles
            out['rosbags'][conn.topic] = {
                'type': conn.msgtype,
                'count': conn.msgcount,
                'format': conn.ext.serialization_format,
                'reliability': qos[0].reliability.name.lower() if qos else None,
                'durability': qos[0].durability.name.lower() if qos else None,
                'digest': conn.digest,
            }
        for conn, _timestamp, data in reader.messages():
            msg = store.deserialize_cdr(data, conn.msgtype)
            out['rosbags'][conn.topic]['last'] = brief(conn.msgtype, msg)
    with path.open('rb') as f:
        for m in read_ros2_messages(f):
            entry = out['mcap_ros2'].setdefault(m.channel.topic, {'count': 0})
            entry['count'] += 1
            entry['schema'] = m.schema.name
            entry['last'] = brief(m.schema.name, m.ros_msg)
    with path.open('rb') as f:
        reader = make_reader(f)
        out['profile'] = reader.get_header().profile
        summary = reader.get_summary()
        out['topic_type_hash'] = {
            c.topic: c.metadata.get('topic_type_hash') for c in summary.channels.values()
        }
        for record in reader.iter_metadata():
            if record.name == 'rosbag2':
                meta = YAML(typ='safe').load(record.metadata['serialized_metadata'])
                out['rosbag2'] = {
                    'version': meta['version'],
                    'storage_identifier': meta['storage_identifier'],
                    'message_count': meta['message_count'],
                    'topics': {
                        t['topic_metadata']['name']: {
                            'type': t['topic_metadata']['type'],
                            'count': t['message_count'],
                            'hash': t['topic_metadata']['type_description_hash'],
                            'qos': YAML(typ='safe').load(
                                t['topic_metadata']['offered_qos_profiles']
                            ),
                        }
                        for t in meta['topics_with_message_count']
                    },
                }
    print(json.dumps(out, sort_keys=True))


if __name__ == '__main__':
    main()
