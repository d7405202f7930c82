"""The baker against every run of NVIDIA's reference bakes in ../shared/vectors/omm.

4-state: no contradicting micro-triangle (T against O), known coverage at least the
reference's minus 0.01 %; where we are known and the reference is not, our state is proven
exact from the alpha's exact min/max over the micro-triangle; where the reference is known
and we are not, the micro-triangle is proven mixed (the reference rounded it). 2-state:
at least 99.9 % agreement with the same promotion.
"""

from __future__ import annotations

import numpy as np
import pytest

from microbake import omm

from .omm_vectors import ADDRESS, FILTER, PROMOTION, cases, expand, load_case, load_run, micro_uvs, runs

RUNS = [(c, r) for c in cases() for r in runs(c)]


@pytest.fixture(scope="module", params=cases())
def case(request):
    return load_case(request.param)


def test_every_case_has_runs():
    assert len(RUNS) >= 20, RUNS
    assert {"synth10k", "GlassVaseFlowers", "AlphaBlendModeTest"} <= set(cases())


def _bake(case, run, **kw):
    m = run.meta
    return omm.bake(
        case.indices,
        case.uvs,
        case.alpha,
        level=run.level,
        format=run.state_format,
        cutoff=m["alpha_cutoff"],
        compare="gt",
        filter=FILTER[m["sampler_filter"]],
        address=ADDRESS[m["sampler_address_mode"]],
        promotion=PROMOTION[m["unknown_state_promotion"]],
        **kw,
    )


@pytest.mark.parametrize(("case_name", "run_name"), RUNS, ids=[f"{c}-{r}" for c, r in RUNS])
def test_against_reference(case_name, run_name):
    case, run = load_case(case_name), load_run(case_name, run_name)
    assert run.meta["alpha_cutoff_greater_state"] == 1 and run.meta["alpha_cutoff_less_equal_state"] == 0
    b = _bake(case, run)
    ours = expand(b.indices, b.descriptor_bytes(), b.array, run.level)
    ref = expand(run.index, run.desc, run.array, run.level)
    if run.state_format == 2:
        assert (ours == ref).mean() >= 0.999
        return
    known_o, known_r = ours < 2, ref < 2
    contradicting = (known_o & known_r) & (ours != ref)
    assert contradicting.sum() == 0
    assert known_o.mean() >= known_r.mean() - 1e-4, (known_o.mean(), known_r.mean())
    m = run.meta
    kw = {"filter": FILTER[m["sampler_filter"]], "address": ADDRESS[m["sampler_address_mode"]]}
    cut = m["alpha_cutoff"]
    # more known than the reference: prove each such state exact
    t, k = np.nonzero(known_o & ~known_r)
    if len(t):
        tri = micro_uvs(case.uvs, case.indices[t], run.level)[np.arange(len(t)), k]
        lo, hi = omm.alpha_ranges(tri, case.alpha, **kw)
        state = ours[t, k]
        assert np.all(np.where(state == 1, lo > cut, hi <= cut)), "a known state the exact range contradicts"
    # less known: the micro-triangle really straddles the cutoff
    t, k = np.nonzero(~known_o & known_r)
    if len(t):
        tri = micro_uvs(case.uvs, case.indices[t], run.level)[np.arange(len(t)), k]
        lo, hi = omm.alpha_ranges(tri, case.alpha, **kw)
        assert np.all((lo <= cut) & (hi > cut)), "we are unknown where the range is uniform"


def test_thread_count_does_not_change_the_output(case):
    run = load_run(case.name, runs(case.name)[0])
    one = _bake(case, run, threads=1)
    for threads in (2, 5):
        other = _bake(case, run, threads=threads)
        assert other.array == one.array
        assert other.descriptor_bytes() == one.descriptor_bytes()
        assert np.array_equal(other.indices, one.indices)
