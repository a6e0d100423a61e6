"""TelemetryRecorder CSV round trip and the reflex time-series plot."""

from __future__ import annotations

import re

import numpy as np
import pytest
from matplotlib.figure import Figure

from tactilereflex_gym.reflex import ReflexParams
from tactilereflex_gym.wrappers import (
    TactileReflexWrapper,
    TelemetryRecorder,
    plot_reflex_timeseries,
    read_telemetry,
)
from tactilereflex_gym.wrappers.plotting import ERR_COLUMNS, WARN_NO_PARAMS
from tactilereflex_gym.wrappers.synthetic_env import SyntheticGraspEnv
from tactilereflex_gym.wrappers.telemetry import ERR_EMPTY, ERR_NO_REFLEX, meta_path


@pytest.fixture(scope="module")
def episode():
    params = ReflexParams.preset("soft")
    env = TactileReflexWrapper(SyntheticGraspEnv(), params=params)
    rec = TelemetryRecorder(params=params)
    env.reset(seed=2)
    infos = []
    for k in range(96):
        a = np.zeros(8, np.float32)
        a[6], a[7] = (0.07 if k < 6 else 0.0), 1200.0
        info = env.step(a)[4]
        infos.append(info)
        rec.record(info)
    return params, rec, infos


def test_csv_round_trip(tmp_path, episode):
    params, rec, infos = episode
    path = rec.to_csv(tmp_path / "ep.csv")
    cols, meta = read_telemetry(path)
    assert meta["params"]["f_lim"] == params.f_lim and meta["n_rows"] == len(infos)
    assert meta_path(path).is_file()
    sent_e = [i["reflex"]["sent_cmd"][1] for i in infos]
    np.testing.assert_allclose(cols["sent_e"], sent_e)
    np.testing.assert_allclose(cols["fn_raw_l"], [i["reflex"]["proxies"]["fn_raw_l"] for i in infos])
    assert list(cols["state"]) == [i["reflex"]["state"] for i in infos]
    np.testing.assert_array_equal(cols["fired_slip"], [int("slip" in i["reflex"]["fired"]) for i in infos])
    dcy = np.array([i["reflex"]["dcy"] for i in infos], float)
    np.testing.assert_array_equal(np.isnan(cols["dcy"]), np.isnan(dcy))
    np.testing.assert_allclose(cols["dcy"][~np.isnan(dcy)], dcy[~np.isnan(dcy)])
    np.testing.assert_allclose(cols["env_time"], [i["time"] for i in infos])
    assert cols["n_slip"][-1] == infos[-1]["reflex"]["n_slip"] > 0


def test_record_needs_reflex_info():
    with pytest.raises(KeyError, match=ERR_NO_REFLEX[:40]):
        TelemetryRecorder().record({"time": 0.0})


def test_empty_recorder_refuses_to_write(tmp_path):
    with pytest.raises(ValueError, match=ERR_EMPTY[:30]):
        TelemetryRecorder().to_csv(tmp_path / "x.csv")


def _hlines(ax):
    return {
        round(float(line.get_ydata()[0]), 6) for line in ax.get_lines() if len(set(line.get_ydata())) == 1
    }


def test_plot_panels_and_thresholds(tmp_path, episode):
    params, rec, infos = episode
    path = rec.to_csv(tmp_path / "ep.csv")
    # thresholds from the recorder, from the CSV sidecar, or given explicitly
    for data, kwargs in ((rec, {}), (path, {}), ([i["reflex"] for i in infos], {"params": params})):
        fig = plot_reflex_timeseries(data, **kwargs)
        assert isinstance(fig, Figure)
        ax_e, ax_f, ax_s, ax_c, ax_k = fig.axes
        assert params.e_max in _hlines(ax_e)
        assert params.f_lim in _hlines(ax_f)
        assert {params.theta_s, params.theta_q} <= _hlines(ax_s)
        assert params.theta_c in _hlines(ax_c)
        slip_ticks = ax_k.collections[0].get_segments()
        assert len(slip_ticks) == infos[-1]["reflex"]["n_slip"]
    fig.savefig(tmp_path / "ep.png")


def test_plot_without_params_warns_and_draws_no_thresholds(episode):
    _, _, infos = episode
    with pytest.warns(UserWarning, match=WARN_NO_PARAMS[:30]):
        fig = plot_reflex_timeseries([i["reflex"] for i in infos])
    assert _hlines(fig.axes[1]) <= {0.0}


def test_plot_names_missing_columns():
    with pytest.raises(KeyError, match=re.escape(ERR_COLUMNS[:30])):
        plot_reflex_timeseries({"sent_e": [1.0]})
