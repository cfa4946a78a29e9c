"""A benchmark whose peer is not installed says so in one line and measures the rest."""

from __future__ import annotations

import sys

from botlab.bench.common import peer, result
from botlab.cli import main


def test_a_missing_peer_is_named_with_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "networkx", None)      # import networkx now raises ImportError
    assert peer("networkx") is None and peer("numpy") is not None
    r = result("x", [])
    assert r["missing_peers"] == ["peer networkx is not installed, so it is not measured: "
                                  "pip install 'networkx>=3' (or pip install -e '.[bench]')"]
    assert result("x", [])["missing_peers"] == []            # said once


def test_bench_astar_without_networkx_measures_the_rest(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "networkx", None)
    assert main(["bench", "astar", "--quick", "--out", str(tmp_path / "a.json")]) == 0
    out, err = capsys.readouterr()
    assert err.count("peer networkx is not installed") == 1 and "Traceback" not in err
    assert "astar built-in/" in out or "astar astar/" in out
    assert "networkx" not in out
