#!/usr/bin/env python3
"""Writes gids.json beside this script: the GID rmw_zenoh_cpp gives three liveliness tokens,
computed independently of firefield's Rust code with PyPI's `xxhash` package.

rmw_zenoh_cpp (liveliness_utils.cpp) hashes the whole token string with XXH3-128 (seed 0)
and copies the low 64 bits, then the high 64 bits, into the 16-byte GID; on a little-endian
machine that is the 128-bit value's little-endian bytes. The JSON maps each token to its GID
as 32 hex digits in that byte order. tests/rmw.rs reads it (no Python at test time).

Run: python3 -m pip install xxhash && python3 make_gids.py
"""

import json
import pathlib

import xxhash

ZID = "aac3178e146ba6f1fc6e6a4085e77f21"
HASH = "RIHS01_" + "5e4a2b8c" * 8

TOKENS = [
    # A node in the root namespace, default enclave, domain 0.
    f"@ros2_lv/0/{ZID}/0/0/NN/%/%/firefield",
    # A publisher of /spot1/firefield/occupancy with the map profile.
    f"@ros2_lv/7/{ZID}/2/5/MP/%/%spot1/firefield/%spot1%firefield%occupancy/"
    f"nav_msgs::msg::dds_::OccupancyGrid_/{HASH}/:1:,1:,:,:,,",
    # A subscription of /goal_pose with the default profile.
    f"@ros2_lv/7/{ZID}/2/6/MS/%/%spot1/firefield/%goal_pose/"
    f"geometry_msgs::msg::dds_::PoseStamped_/{HASH}/::,10:,:,:,,",
]


def gid(token: str) -> str:
    h = xxhash.xxh3_128(token.encode("utf-8")).intdigest()
    low64 = h & 0xFFFF_FFFF_FFFF_FFFF
    high64 = h >> 64
    return (low64.to_bytes(8, "little") + high64.to_bytes(8, "little")).hex()


def main() -> None:
    out = pathlib.Path(__file__).with_name("gids.json")
    gids = {token: gid(token) for token in TOKENS}
    out.write_text(json.dumps(gids, indent=2) + "\n")


if __name__ == "__main__":
    main()
