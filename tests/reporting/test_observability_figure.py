"""The figure of what the usual sensor sets see (railmc.reporting.observability)."""
import numpy as np
import pytest

from railmc.reporting.observability import SENSOR_SETS, fig_observability, sensor_sets, write_observability


def test_the_figure_draws_every_channel_and_set_and_refuses_to_overwrite(tmp_path):
    sets = sensor_sets(wavelengths=np.geomspace(0.5, 200.0, 60))
    assert list(sets) == list(SENSOR_SETS) == ["bounce alone", "bounce + pitch", "bounce + gyro",
                                                 "bounce + trailing bogie", "all"]
    fig = fig_observability(sets)
    gains, ratios = fig.axes[:2]
    assert [line.get_label().split(" (")[0] for line in gains.get_lines()
            if not line.get_label().startswith("_")] == list(SENSOR_SETS["all"])
    assert [line.get_label() for line in ratios.get_lines() if not line.get_label().startswith("_")] == list(sets)
    path = write_observability(tmp_path / "observability.png", sets)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(FileExistsError, match="overwrite"):
        write_observability(path, sets)
