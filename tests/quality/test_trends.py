"""Trends of segments over passes: the fit against scipy's linregress, projected dates against the line's own
crossing, and ``railmc history DB --trends DIR`` on a real SQLite history."""
import datetime as dt
import hashlib

import numpy as np
import pandas as pd
import pytest
from cli_errors import one_line_error
from scipy import stats

import railmc
from railmc.cli import main
from railmc.history import History, PassInfo
from railmc.quality.trends import HORIZON_YEARS, TREND_COLUMNS, segment_trends

LIMITS = railmc.quality_limits(150)  # D1 alert 6 mm, intervention 10 mm, immediate 23 mm; D1 std alert 1.4 mm
DATES = pd.date_range("2024-01-01", periods=10, freq="36D")


def history_frame(d1_max, d1_std=None, starts=(0.0, 200.0)):
    """Segments of one line over DATES: ``d1_max(k, day)`` and ``d1_std(k, day)`` in mm for segment k."""
    rows = []
    for date in DATES:
        day = float((date - DATES[0]).days)
        for k, start in enumerate(starts):
            rows.append({"line": "A", "date": date, "segment_start": start, "segment_end": start + 200.0,
                         "D1_max": d1_max(k, day), "D1_std": (d1_std or (lambda k, d: 0.5))(k, day)})
    return pd.DataFrame(rows)


def test_the_slope_and_its_interval_are_linregress_s():
    rng = np.random.default_rng(3)
    noise = rng.standard_normal((len(DATES), 2))
    frame = history_frame(lambda k, d: 3.0 + 0.004 * d * (k + 1) + 0.2 * noise[int(d) // 36, k])
    trends = segment_trends(frame, LIMITS, confidence=0.9)
    assert list(trends.columns[:len(TREND_COLUMNS)]) == list(TREND_COLUMNS)
    for k in range(2):
        row = trends[(trends["statistic"] == "D1_max") & (trends["segment_start"] == 200.0 * k)].iloc[0]
        days = (DATES - DATES[0]).days.to_numpy(dtype=float)
        fit = stats.linregress(days, 3.0 + 0.004 * days * (k + 1) + 0.2 * noise[:, k])
        half = stats.t.ppf(0.95, len(days) - 2) * fit.stderr
        assert row["slope_per_year"] == pytest.approx(365.25 * fit.slope, rel=1e-10)
        assert row["slope_per_year_lo"] == pytest.approx(365.25 * (fit.slope - half), rel=1e-10)
        assert row["slope_per_year_hi"] == pytest.approx(365.25 * (fit.slope + half), rel=1e-10)
        assert row["passes"] == 10 and row["last_date"] == DATES[-1]


def test_a_noise_free_trend_reaches_each_limit_on_the_line_s_own_date():
    """3 mm growing 0.01 mm a day: alert (6 mm) on day 300, intervention (10 mm) on day 700, immediate action (23 mm)
    on day 2000; with no scatter the band is the line, so the early and late dates are the same day."""
    frame = history_frame(lambda k, d: 3.0 + 0.01 * d + 1e-12 * k)
    row = segment_trends(frame, LIMITS).query("statistic == 'D1_max' and segment_start == 0").iloc[0]
    for name, day in (("alert", 300), ("intervention", 700), ("immediate_action", 2000)):
        expected = DATES[0] + pd.Timedelta(days=day)
        for suffix in ("date", "date_early", "date_late"):
            assert abs((row[f"{name}_{suffix}"] - expected).days) <= 1, (name, suffix, row[f"{name}_{suffix}"])
        assert row[f"{name}_limit"] == pytest.approx(1e3 * getattr(LIMITS, {"alert": "d1_alert", "intervention":
                                                     "d1_intervention", "immediate_action":
                                                     "d1_immediate_action"}[name]))


def test_scatter_widens_the_dates_and_a_flat_segment_reaches_nothing():
    rng = np.random.default_rng(5)
    scatter = 0.3 * rng.standard_normal(len(DATES))
    frame = history_frame(lambda k, d: (3.0 + 0.01 * d if k == 0 else 2.0) + scatter[int(d) // 36])
    trends = segment_trends(frame, LIMITS)
    growing = trends.query("statistic == 'D1_max' and segment_start == 0").iloc[0]
    assert growing["intervention_date_early"] < growing["intervention_date"] < growing["intervention_date_late"]
    flat = trends.query("statistic == 'D1_max' and segment_start == 200").iloc[0]
    if flat["slope_per_year"] <= 0:
        assert pd.isna(flat["alert_date"]) and pd.isna(flat["alert_date_early"])
    else:  # a slope of noise: far beyond the passes, and the band's lower edge never reaches the limit
        assert pd.isna(flat["alert_date_late"])
    horizon = DATES[-1] + pd.Timedelta(days=365.25 * HORIZON_YEARS + 1)
    assert all(pd.isna(v) or v <= horizon for v in trends.filter(like="_date").stack())


def test_bad_segments_are_refused():
    frame = history_frame(lambda k, d: 3.0)
    with pytest.raises(ValueError, match=r"lacks the column\(s\) \['D1_std'\]"):
        segment_trends(frame.drop(columns="D1_std"), LIMITS)
    with pytest.raises(ValueError, match="2 lines"):
        segment_trends(pd.concat([frame, frame.assign(line="B")]), LIMITS)
    with pytest.raises(ValueError, match="confidence must be"):
        segment_trends(frame, LIMITS, confidence=1.5)
    one_day = frame[frame["date"] == DATES[0]]
    assert segment_trends(one_day, LIMITS).empty  # one date: no trend, no row


def test_railmc_history_trends_writes_the_table_and_the_figure(tmp_path, capsys):
    db = tmp_path / "history.sqlite"
    frame = history_frame(lambda k, d: 3.0 + 0.01 * d * k, lambda k, d: 0.5 + 0.001 * d)
    with History(db) as history:
        for k, date in enumerate(DATES):
            rows = frame[frame["date"] == date].drop(columns=["line", "date"]).assign(limit_class="ok")
            history.append(rows, PassInfo(line="A", date=date.date(), recording=f"pass{k}.csv",
                                          recording_sha256=hashlib.sha256(str(k).encode()).hexdigest(),
                                          max_speed_kmh=143.0))
    out = tmp_path / "trends"
    assert main(["history", str(db), "--trends", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "trends of 2 segments over 10 passes, 2024-01-01 to 2024-11-20 (limits for 150 km/h)" in printed
    assert "first to reach the intervention limit: 200-400 m on 2025-12-01" in printed  # day 700
    table = pd.read_csv(out / "trends.csv")
    assert len(table) == 4 and set(table["statistic"]) == {"D1_std", "D1_max"}
    assert (out / "trends.png").stat().st_size > 10_000 and (out / "trends.svg").exists()
    before = (out / "trends.csv").read_bytes()
    assert main(["history", str(db), "--trends", str(out)]) == 2
    one_line_error(capsys, r"--trends .*trends.csv exists: replace the trends with --overwrite")
    assert (out / "trends.csv").read_bytes() == before
    assert main(["history", str(db), "--limits", "x.toml"]) == 2
    one_line_error(capsys, r"--limits: for the limits of --trends")
    with History(db) as history:
        history.append(frame[frame["date"] == DATES[0]].drop(columns=["line", "date"]),
                       PassInfo(line="B", date=dt.date(2024, 1, 1), recording_sha256="0" * 64))
    assert main(["history", str(db), "--trends", str(tmp_path / "t2")]) == 2
    one_line_error(capsys, r"--trends: the history holds 2 lines \('A', 'B'\): choose one with --line")
    assert main(["history", str(db), "--trends", str(tmp_path / "t2"), "--line", "B"]) == 2
    one_line_error(capsys, r"a trend needs passes on two dates or more")
    assert not (tmp_path / "t2").exists()
