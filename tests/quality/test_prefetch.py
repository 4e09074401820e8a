"""Loading the quality network ahead of the detection (``prefetch_quality_source``): one load
however many callers, its errors raised unchanged in the caller's own later call."""

from __future__ import annotations

import threading
import time

import pytest
import torch

from studio.errors import StudioError
from studio.quality import base
from studio.quality.base import get_quality_source, prefetch_quality_source
from studio.quality.network import NetworkQuality


@pytest.fixture(autouse=True)
def _fresh_cache():
    """Each test starts and ends without cached networks."""
    base._cached_network.cache_clear()
    yield
    base._cached_network.cache_clear()


@pytest.fixture
def slow_load(monkeypatch):
    """NetworkQuality.load replaced by a slow stand-in that counts its calls and records the
    torch thread count it ran with."""
    calls: list[tuple[str, int]] = []

    class Loaded:
        name = "network"

    def load(cls, path, params=None, device=None):
        calls.append((str(path), torch.get_num_threads()))
        time.sleep(0.3)
        return Loaded()

    monkeypatch.setattr(NetworkQuality, "load", classmethod(load))
    return calls


def test_a_call_during_the_prefetch_waits_for_it_and_gets_the_same_network(tmp_path, slow_load):
    ckpt = tmp_path / "net.pt"
    ckpt.write_bytes(b"stand-in")
    threads = torch.get_num_threads()
    t = prefetch_quality_source("network", ckpt)
    assert isinstance(t, threading.Thread) and t.daemon
    got: list = []
    others = [threading.Thread(target=lambda: got.append(get_quality_source("auto", ckpt)[0]))
              for _ in range(3)]
    for o in others:
        o.start()
    net, msg = get_quality_source("network", ckpt)
    for o in [t, *others]:
        o.join(5)
    assert len(slow_load) == 1  # loaded once, by the prefetch
    assert all(g is net for g in got) and msg == "quality: network (net.pt)"
    assert slow_load[0][1] == 1  # the prefetch loads on one thread ...
    assert torch.get_num_threads() == threads  # ... and leaves the caller's count as it was


def test_nothing_to_prefetch_for_the_analytic_q(slow_load):
    assert prefetch_quality_source("analytic") is None
    assert prefetch_quality_source("no-such-source") is None
    assert not slow_load


@pytest.mark.parametrize("content", [None, b"", b"not a torch file at all"])
def test_a_failed_prefetch_raises_nothing_and_the_later_call_raises_as_without_it(tmp_path,
                                                                                   content):
    ckpt = tmp_path / "net.pt"
    if content is not None:
        ckpt.write_bytes(content)
    with pytest.raises(StudioError) as plain:
        get_quality_source("network", ckpt)
    errors: list = []
    old_hook = threading.excepthook
    threading.excepthook = lambda args: errors.append(args)  # an escaping error lands here
    try:
        t = prefetch_quality_source("network", ckpt)
        if t is not None:
            t.join(30)
    finally:
        threading.excepthook = old_hook
    assert not errors
    with pytest.raises(StudioError) as after:
        get_quality_source("network", ckpt)
    assert str(after.value) == str(plain.value) and type(after.value) is type(plain.value)


def test_the_prefetch_loads_the_real_network_that_the_call_returns():
    """With the shipped checkpoint: the detection's call gets the prefetched network."""
    from studio.quality.network import default_checkpoint

    if not default_checkpoint().is_file():
        pytest.skip("no shipped checkpoint")
    t = prefetch_quality_source("auto")
    net, _ = get_quality_source("auto")
    t.join(60)
    assert get_quality_source("auto")[0] is net and net.name == "network"


def test_studio_detect_with_a_damaged_checkpoint_fails_as_before(tmp_path, capsys, monkeypatch):
    """``studio detect`` prefetches the network; a damaged checkpoint still ends the run with
    the one-line error naming the file (exit 2), and no load is left running. The same
    error as the pipeline's own call without a prefetch."""
    from studio.cli import main
    from studio.resources import sample_scenes_dir

    ckpt = tmp_path / "net.pt"
    ckpt.write_bytes(b"\x00" * 64)
    with pytest.raises(StudioError) as plain:
        get_quality_source("network", ckpt)
    started: list[threading.Thread] = []
    real = base.prefetch_quality_source
    monkeypatch.setattr(base, "prefetch_quality_source",
                        lambda *a, **k: started.append(real(*a, **k)) or started[-1])
    scene = sample_scenes_dir() / "typical_0000"
    rc = main(["detect", str(scene), "--quality", "network", "--checkpoint", str(ckpt),
               "--out", str(tmp_path / "g.json"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and err.strip() == f"studio detect: error: {plain.value}"
    assert len(started) == 1 and not started[0].is_alive()
    assert not (tmp_path / "g.json").exists()
