"""The rosbags peer of issue 7: read and deserialise every message of a bag.

Usage: python bench/rosbags_read.py BAG_DIR  -> prints the message count.

The bag's own message definitions (stored in the rosbag2 MCAP schemas) are
registered by AnyReader, so meshwatch's custom types need no typestore entry.
"""
import sys
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore


def main() -> None:
    bag = Path(sys.argv[1])
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    count = 0
    with AnyReader([bag], default_typestore=typestore) as reader:
        for connection, _timestamp, rawdata in reader.messages():
            reader.deserialize(rawdata, connection.msgtype)
            count += 1
    print(count)


if __name__ == "__main__":
    main()
