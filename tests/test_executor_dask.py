"""The executor interface: chunked simulations and the random-search campaign do not depend on how
they are split (chunk size, executor, worker count), on a process pool or on a Dask cluster."""

import math

import numpy as np
import pytest

from usv_verify.analyses.invariance import Variant
from usv_verify.sim.types import Mode
from usv_verify.errors import InvalidParameter
from usv_verify.sim.executor import (ProcessExecutor, SerialExecutor, get_executor, simulate_chunked,
                                 simulate_split)
from usv_verify.model.human import Joystick
from usv_verify.analyses.invariance import AdversaryDomain, campaign, random_campaign
from usv_verify.profiles import get_budget
from usv_verify.scenarios.shipped import get_scenario
from usv_verify.sim.simulator import SimOptions, simulate

SC = get_scenario("paper-fig3-pa1")
DOMAIN = AdversaryDomain(horizon=4.0)
CONSISTENT = Variant(name="consistent")
HUMAN_ONLY = Variant(name="human-only", mode=Mode.HUMAN)
VARIANTS = [CONSISTENT, HUMAN_ONLY]
N_RANDOM, SEED = 16, 20261213


def _problem(B=11):
    rng = np.random.default_rng(7)
    return SC.problem(eta0=SC.eta0 + rng.normal(0, 0.002, (B, 3)), V0=np.tile(SC.V0, (B, 1)),
                      joystick=Joystick(kind="constant", level=rng.uniform(-1, 1, (B, 3))),
                      names=tuple(f"r{i}" for i in range(B)))


def _assert_same_result(a, b):
    assert a.names == b.names and a.modes == b.modes and a.clocks == b.clocks and a.blends == b.blends
    assert a.status == b.status and a.messages == b.messages and a.settling_time == b.settling_time
    np.testing.assert_array_equal(a.t_stop, b.t_stop)
    for f in a.summary.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(a.summary, f), getattr(b.summary, f), err_msg=f)


def test_chunked_simulation_does_not_depend_on_chunking_or_executor():
    p = _problem()
    modes = ["shared", "human", "auto"] * 3 + ["shared", "shared"]  # rows differ: chunks must keep the order
    o = SimOptions(t_final=1.0, keep_series=False)
    one = simulate(p, modes, o)
    serial = SerialExecutor()
    for size in (3, 5, 100):
        _assert_same_result(one, simulate_chunked(p, modes, o, executor=serial, chunk_size=size))
    with ProcessExecutor(2) as ex:
        _assert_same_result(one, simulate_chunked(p, modes, o, executor=ex, chunk_size=3))
        _assert_same_result(one, simulate_chunked(p, modes, o, executor=ex, chunk_size=None))
    _assert_same_result(one, simulate_split(p, modes, o, workers=2))


def test_chunked_simulation_rejects_series_and_bad_chunks():
    p = _problem(3)
    with pytest.raises(InvalidParameter, match="keep_series"):
        simulate_chunked(p, "shared", SimOptions(t_final=0.1), executor=SerialExecutor(), chunk_size=2)
    o = SimOptions(t_final=0.1, keep_series=False)
    for bad in (0, -1, 2.5, True):
        with pytest.raises(InvalidParameter, match="chunk_size"):
            simulate_chunked(p, "shared", o, executor=SerialExecutor(), chunk_size=bad)
    with pytest.raises(InvalidParameter, match="mode"):
        simulate_chunked(p, ["shared"] * 2, o, executor=SerialExecutor(), chunk_size=2)


@pytest.mark.parametrize("spec, kind, workers", [(None, ProcessExecutor, None), ("serial", SerialExecutor, 1),
                                                 ("processes", ProcessExecutor, None),
                                                 ("processes:3", ProcessExecutor, 3),
                                                 (" Processes:1 ", ProcessExecutor, 1)])
def test_get_executor_parses_local_specs(spec, kind, workers):
    with get_executor(spec) as ex:
        assert type(ex) is kind
        if workers is not None:
            assert ex.workers == workers


@pytest.mark.parametrize("spec", ["", "thread", "processes:", "processes:0", "processes:-2", "processes:x",
                                  "tcp://", "tcp://host", "tcp://host:port", "tcp://host:70000", "tcp://:8786",
                                  "tcp://host:8786/path", "http://host:8786", "localhost:8786", 3])
def test_get_executor_rejects_anything_else(spec):
    with pytest.raises(InvalidParameter, match="scheduler"):
        get_executor(spec)


def _serial_campaign(chunk_size):
    return random_campaign(SC, DOMAIN, VARIANTS, n_random=N_RANDOM, chunk_size=chunk_size, seed=SEED,
                           executor=SerialExecutor())


def _verdict_view(rep):
    ref = rep.refined
    return {"n_trajectories": rep.n_trajectories, "best_robustness": rep.best_robustness,
            "best_case": rep.best_case, "best_phase": rep.best_phase,
            "first_violation_at": rep.first_violation_at, "margins": rep.margins, "phases": rep.phases,
            "refined": (ref.min_margin.tolist(), ref.robustness.tolist(), ref.status, ref.max_speed.tolist())}




@pytest.fixture(scope="module")
def serial_reports():
    return _serial_campaign(N_RANDOM)  # one chunk: the reference


def test_random_campaign_does_not_depend_on_chunking_or_processes(serial_reports):
    with ProcessExecutor(2) as ex:
        chunked = random_campaign(SC, DOMAIN, VARIANTS, n_random=N_RANDOM, chunk_size=5, seed=SEED, executor=ex)
    for v in VARIANTS:
        assert _verdict_view(chunked[v.name]) == _verdict_view(serial_reports[v.name])
        assert chunked[v.name].n_simulations == math.ceil(N_RANDOM / 5)
    assert serial_reports["human-only"].violated  # the baseline leaves P_a: the comparison covers a violation
    assert serial_reports["consistent"].n_trajectories == N_RANDOM


def test_random_campaign_is_the_random_phase_of_campaign():
    # with one draw (batch >= n_random) and no variant refuted by the paper case, campaign's random phase
    # sees the same candidates in the same order
    ref = campaign(SC, DOMAIN, VARIANTS, n_random=N_RANDOM, batch=N_RANDOM, hypothesis_batches=0,
                   de_generations=0, seed=SEED)
    got = random_campaign(SC, DOMAIN, VARIANTS, n_random=N_RANDOM, chunk_size=6, seed=SEED,
                          executor=SerialExecutor(), include_paper=True)
    for v in VARIANTS:
        assert ref[v.name].phases == {"paper": 1, "random": N_RANDOM}
        assert _verdict_view(got[v.name]) == _verdict_view(ref[v.name]), v.name


def test_random_campaign_rejects_bad_arguments():
    run = dict(n_random=4, chunk_size=2, seed=1, executor=SerialExecutor())
    with pytest.raises(InvalidParameter, match="variants"):
        random_campaign(SC, DOMAIN, [], **run)
    with pytest.raises(InvalidParameter, match="distinct"):
        random_campaign(SC, DOMAIN, [CONSISTENT, CONSISTENT], **run)
    with pytest.raises(InvalidParameter, match="n_random"):
        random_campaign(SC, DOMAIN, VARIANTS, **{**run, "n_random": 0})


# Warnings: none is exempted. pytest's filterwarnings = error stays on for the Dask tests, on purpose: the
# warnings a LocalCluster is known for are prevented by construction, not silenced -- "Port 8787 is already in
# use" (the scheduler's HTTP endpoint is bound to 127.0.0.1:0, no dashboard), unclosed sockets and event loops
# left to the garbage collector (the fixture closes client and cluster explicitly), and "Sending large graph"
# (arguments shared by every task are scattered once). With dask/distributed 2026.11 none is emitted; a new
# one should fail here and be looked at, not be absorbed.
@pytest.fixture(scope="module")
def dask_executor():
    pytest.importorskip("distributed", reason="dask[distributed] is not installed (pip install 'usv-verify[dask]')")
    from usv_verify.sim.executor import DaskExecutor

    ex = DaskExecutor("local")
    yield ex
    ex.close()


def test_random_campaign_on_a_dask_cluster_equals_the_serial_run(dask_executor, serial_reports):
    ex = dask_executor
    assert ex.workers == 2
    cluster = ex.client.cluster
    assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
    assert all(addr.startswith("tcp://127.0.0.1:") for addr in ex.client.nthreads())
    assert cluster.scheduler.http_server.address == "127.0.0.1" and "dashboard" not in ex.describe()
    dist = random_campaign(SC, DOMAIN, VARIANTS, n_random=N_RANDOM, chunk_size=3, seed=SEED, executor=ex)
    assert set(dist) == {v.name for v in VARIANTS}
    for v in VARIANTS:
        assert _verdict_view(dist[v.name]) == _verdict_view(serial_reports[v.name]), v.name
    assert dist["human-only"].violated


def test_chunked_simulation_on_a_dask_cluster(dask_executor):
    p = _problem(7)
    o = SimOptions(t_final=0.5, keep_series=False)
    _assert_same_result(simulate(p, "shared", o), simulate_chunked(p, "shared", o, executor=dask_executor,
                                                                   chunk_size=2))


def test_a_scheduler_address_connects_to_a_running_cluster(dask_executor):
    import operator

    address = dask_executor.client.cluster.scheduler_address
    with get_executor(address) as remote:
        assert remote.describe().startswith(f"dask {address}")
        assert remote.map(operator.add, [1, 2, 3], [10, 20, 30]) == [11, 22, 33]
        assert remote.map(operator.add, [], []) == []
    assert dask_executor.map(operator.neg, [1, 2]) == [-1, -2]  # closing the remote client keeps the cluster


def test_an_unreachable_scheduler_is_a_clear_error(dask_executor):
    import socket

    from usv_verify.sim.executor import DaskExecutor

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(InvalidParameter, match=r"scheduler='tcp://127.0.0.1:\d+'.*no Dask scheduler answered"):
        DaskExecutor(f"tcp://127.0.0.1:{port}", timeout=1.0)
