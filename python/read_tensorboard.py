"""Reads a nudge store's TensorBoard event files back with TensorBoard's own
reader, and prints every scalar as JSON: {tag: [[step, value], ...]}.

    python3 python/read_tensorboard.py STORE/tensorboard
"""

import json
import sys

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator


def main() -> None:
    folder = sys.argv[1]
    # size_guidance 0: keep every scalar, not TensorBoard's default sample.
    accumulator = EventAccumulator(folder, size_guidance={"scalars": 0})
    accumulator.Reload()
    scalars = {
        tag: [[event.step, event.value] for event in accumulator.Scalars(tag)]
        for tag in accumulator.Tags()["scalars"]
    }
    json.dump(scalars, sys.stdout)


if __name__ == "__main__":
    main()
