"""Scenario sources: WOMD TFRecords, ScenarioNet pickles (SUMO writes the latter), all -> Scenario.

``iter_scenarios(paths)`` is the one entry point the later stages use: files or folders of either
format, detected by content, every Scenario validated at this boundary.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator

from vgtraj.errors import InputError
from vgtraj.scenario import Scenario
from vgtraj.sources.detect import PICKLE, detect_format, expand_paths
from vgtraj.sources.scenarionet import (
    read_scenarionet,
    safe_load_pickle,
    scenario_from_scenarionet_dict,
    scenario_to_scenarionet_dict,
)
from vgtraj.sources.womd import count_skipped, iter_womd, read_womd, write_womd_tfrecord

__all__ = ["iter_scenarios", "read_womd", "read_scenarionet", "scenario_from_scenarionet_dict",
           "safe_load_pickle", "scenario_to_scenarionet_dict", "write_womd_tfrecord", "detect_format"]


def iter_scenarios(paths: str | os.PathLike | Iterable[str | os.PathLike], skip_bad: bool = False,
                   counts: dict | None = None) -> Iterator[Scenario]:
    """Every scenario in ``paths`` (files or folders, recursively in sorted order), validated.

    Without ``skip_bad`` the first bad file or record raises InputError / ScenarioError (naming file,
    record, scene and field). With it, bad ones are skipped: ``counts["skipped"]`` grows and
    ``counts["errors"]`` collects the messages. ``counts["scenarios"]`` counts what was yielded and
    ``counts["ignored"]`` the non-scene files passed over inside folders.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    counts = {} if counts is None else counts
    for key, default in (("scenarios", 0), ("skipped", 0), ("ignored", 0), ("errors", [])):
        counts.setdefault(key, default)
    for given in paths:
        try:
            for path, fmt in expand_paths([given], counts):
                if fmt == PICKLE:
                    try:
                        scenario = read_scenarionet(path)
                    except InputError as exc:
                        if not skip_bad:
                            raise
                        count_skipped(counts, exc)
                        continue
                    counts["scenarios"] += 1
                    yield scenario
                else:
                    for scenario in iter_womd(path, skip_bad=skip_bad, counts=counts):
                        counts["scenarios"] += 1
                        yield scenario
        except InputError as exc:  # a named path that is missing or not a scene file
            if not skip_bad:
                raise
            count_skipped(counts, exc)

