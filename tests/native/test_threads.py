"""Thread counts: capped at the CPUs the process may use (same bytes whatever is asked), and a
helper thread that cannot start is an error, not a hang or an abort."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from microbake import _threads, dispc1, omm

from .test_dispc1_mesh import mesh_values, quad_grid


def test_clamp_is_between_one_and_the_cpus() -> None:
    cpus = _threads.available_cpus()
    assert _threads.clamp(0) == 1 and _threads.clamp(-5) == 1
    assert _threads.clamp(100000) == cpus and _threads.clamp(10**12) == cpus


def test_huge_thread_counts_give_the_same_bytes() -> None:
    rng = np.random.default_rng(2)
    indices = quad_grid(6, 6, rng, rotate=True)
    levels = np.full(len(indices), 4)
    values = mesh_values(indices, levels, 6, rng, "detail")
    one = dispc1.compress_mesh(indices, levels, values, threads=1)
    many = dispc1.compress_mesh(indices, levels, values, threads=100000)
    assert many.data == one.data and np.array_equal(many.decoded, one.decoded)
    dec = dispc1.decompress_mesh(levels, one.data, one.byte_offsets, one.block_formats, threads=10**12)
    assert np.array_equal(dec, one.decoded)
    alpha = (rng.random((64, 64)) * 255).astype(np.uint8)
    uvs = rng.random((30, 2)).astype(np.float32)
    tris = rng.integers(0, 30, (20, 3)).astype(np.uint32)
    a = omm.bake(tris, uvs, alpha, level=5, format=4, threads=1)
    b = omm.bake(tris, uvs, alpha, level=5, format=4, threads=100000)
    assert a.array == b.array and np.array_equal(a.index_buffer(), b.index_buffer())


def run_limited(code: str) -> subprocess.CompletedProcess[str]:
    """`code` in a fresh interpreter whose address space is capped at what it uses + `slack` MiB
    (set by the code), so that thread stacks cannot be mapped."""
    prelude = textwrap.dedent(
        """
        import resource
        import numpy as np
        from microbake import dispc1
        def cap(slack_mib):
            vm = int(next(l for l in open("/proc/self/status") if l.startswith("VmSize")).split()[1]) * 1024
            resource.setrlimit(resource.RLIMIT_AS, (vm + slack_mib * 2**20, resource.RLIM_INFINITY))
        """
    )
    return subprocess.run(
        [sys.executable, "-c", prelude + textwrap.dedent(code)], capture_output=True, text=True, timeout=120
    )


def test_thread_counts_beyond_what_can_start_do_not_abort() -> None:
    # 100000 helpers of 8 MiB stacks do not fit in 4 GiB: before the cap the constructor threw
    # half way and unwound over joinable threads (std::terminate, SIGABRT)
    r = run_limited(
        """
        import resource
        resource.setrlimit(resource.RLIMIT_AS, (4 * 2**30, resource.RLIM_INFINITY))
        idx = np.array([[0, 1, 2], [0, 2, 3]], np.uint32)
        lv = np.array([4, 4])
        vals = np.arange(2 * 153, dtype=np.uint16) % 2048
        a = dispc1.compress_mesh(idx, lv, vals, threads=100000)
        b = dispc1.compress_mesh(idx, lv, vals, threads=1)
        print(a.data == b.data)
        """
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "True"


def test_a_helper_that_cannot_start_is_an_error() -> None:
    # no room for one more thread stack: the call raises, and the process goes on
    r = run_limited(
        """
        idx = np.array([[0, 1, 2], [0, 2, 3]], np.uint32)
        lv = np.array([4, 4])
        vals = np.arange(2 * 153, dtype=np.uint16) % 2048
        ok = dispc1.compress_mesh(idx, lv, vals, threads=1)
        cap(1)
        try:
            dispc1.compress_mesh(idx, lv, vals, threads=2)
            print("no error")
        except (RuntimeError, MemoryError) as e:
            print("error:", type(e).__name__, e)
        print(dispc1.compress_mesh(idx, lv, vals, threads=1).data == ok.data)
        """
    )
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert lines[0].startswith("error: RuntimeError could not start 1 worker thread"), r.stdout
    assert lines[-1] == "True"


def test_a_canceled_token_stops_the_compressor() -> None:
    from microbake.cancel import CancelToken
    from microbake.errors import Canceled, MicrobakeError

    rng = np.random.default_rng(4)
    indices = quad_grid(4, 4, rng, rotate=False)
    levels = np.full(len(indices), 5)
    values = mesh_values(indices, levels, 4, rng, "noise")
    token = CancelToken()
    out = dispc1.compress_mesh(indices, levels, values, cancel=token)  # not canceled: a normal result
    assert not token.canceled and out.edge_mismatches == 0
    token.cancel()
    assert token.canceled
    with pytest.raises(Canceled):
        dispc1.compress_mesh(indices, levels, values, cancel=token, threads=2)
    assert issubclass(Canceled, MicrobakeError)
