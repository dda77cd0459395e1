"""A corpus of broken scenario files (tests/data/bad_scenarios/): `shoal run` refuses each
with one line naming the key and the reason (its `# expect:` first line), exit 2, no
traceback, before any process starts."""

from pathlib import Path

import pytest

from shoal.cli import main

CORPUS = sorted((Path(__file__).parent / "data" / "bad_scenarios").glob("*.toml"))


def test_the_corpus_is_there():
    assert len(CORPUS) >= 15


@pytest.mark.parametrize("path", CORPUS, ids=lambda p: p.stem)
def test_broken_scenario_gives_one_clear_line(path, capsys, tmp_path):
    expect = path.read_text().splitlines()[0].removeprefix("# expect: ").strip()
    code = main(["run", str(path), "--out", str(tmp_path / "run"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert expect in err and str(path) in err, err
    assert not (tmp_path / "run").exists()  # refused before any process or RUN_DIR
