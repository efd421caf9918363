"""Studies: the built-in ones, study files, and their errors naming the bad field."""

from __future__ import annotations

from pathlib import Path

import pytest

from launch.studies import STUDIES, StudyError, load_study


def test_the_built_in_studies_are_the_issues_readings_at_ten_seeds() -> None:
    assert load_study("paper").runs == 20
    euclid = load_study("euclidean-loc")
    assert (euclid.metric, euclid.comms, euclid.runs) == ("euclidean", ("loc",), 10)
    for name, field in (("cell", "agent.planning_medoid=cell"),
                        ("latency", "agent.alloc_latency=paper")):
        s = STUDIES[name]
        assert (s.methods, s.comms, s.exts, s.settings) == (("voronoi",), ("loc",),
                                                            ("std", "ext"), (field,))
    straight = STUDIES["planning-partition"]
    assert (straight.metric, straight.comms, straight.settings) == (
        "euclidean", ("loc",), ("agent.planning_metric=partition",))


def test_a_study_file_gives_its_fields_and_is_named_by_its_stem(tmp_path: Path) -> None:
    path = tmp_path / "wind.toml"
    path.write_text('runs = 4\nworld = "maze"\nexts = ["ext"]\n'
                    'settings = ["agent.replan=immediate"]\n')
    s = load_study(str(path))
    assert (s.name, s.runs, s.world, s.exts, s.settings) == (
        "wind", 4, "maze", ("ext",), ("agent.replan=immediate",))
    assert s.metric == "geodesic" and s.methods == ()


@pytest.mark.parametrize(("text", "message"), [
    ("runz = 4\n", "unknown field 'runz'"),
    ('runs = "4"\n', "runs must be int"),
    ("runs = true\n", "runs must be int"),
    ('exts = "ext"\n', "exts must be a list of strings"),
    ("runs = \n", "wind.toml"),
])
def test_a_bad_study_file_names_the_bad_field(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "wind.toml"
    path.write_text(text)
    with pytest.raises(StudyError, match=message):
        load_study(str(path))


def test_an_unknown_study_lists_the_known_ones(tmp_path: Path) -> None:
    with pytest.raises(StudyError, match="paper, euclidean-loc, cell, latency, planning-partition"):
        load_study("celll")
    with pytest.raises(StudyError, match="cannot read"):
        load_study(str(tmp_path / "missing.toml"))


def test_flags_beside_a_study_override_its_fields_and_add_settings() -> None:
    s = STUDIES["latency"].overridden(runs=3, exts=["ext"], settings=["agent.replan=immediate"])
    assert (s.runs, s.exts, s.methods, s.world) == (3, ("ext",), ("voronoi",), "all")
    assert s.settings == ("agent.alloc_latency=paper", "agent.replan=immediate")
    assert STUDIES["latency"].overridden(runs=None) == STUDIES["latency"]
