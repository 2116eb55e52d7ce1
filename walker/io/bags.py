"""Opening ROS bags for reading (ROS 1 `.bag`, ROS 2 folders and bare `.db3`/`.mcap` files).

ROS 1 bags embed the definition of every type, so rosbags' AnyReader builds its types from
them. A ROS 2 bag is read with the plain rosbag2 Reader and decoded with the ROS 2 Humble store:
AnyReader would also parse and hash the definitions of every other topic, and fails on some it
does not know (service events of `--all-services`, `pkg/srv/Name_Event`), although walker never
reads them. The types walker decodes have the same layout in every ROS 2 distribution.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from walker.optional import optional_import


@contextmanager
def open_bag(path: Path, error: Callable[[str], Exception]
             ) -> Iterator[tuple[Any, Callable[[bytes, str], Any]]]:
    """(reader with `topics`, `connections`, `messages()`, deserialize(raw, type)); `error`
    builds the exception when rosbags is missing."""
    # rosbags is optional: a CSV-only user never needs it.
    optional_import("rosbags.highlevel", package="rosbags", needed_for="reading ROS bags",
                    extra="ros", error=error)
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    if path.suffix.lower() == ".bag":
        with AnyReader([path]) as reader:
            yield reader, reader.deserialize
    else:
        typestore = get_typestore(Stores.ROS2_HUMBLE)
        with Reader(path) as reader:
            yield reader, typestore.deserialize_cdr
