"""The figures of ``sim --plot`` and ``analyze --plot``, as drawn (each figure's lines and
legend, read before it is saved) and as written (the PNG files, the paths printed)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from gcf_mesh.analysis import plots
from gcf_mesh.cli import app

ROOT = Path(__file__).resolve().parents[2]
FIG8 = ROOT / "configs" / "fig08_triangle_column.yaml"
V0 = ROOT / "tests" / "data" / "recording_v0.mcap"  # fig 8, path leader 5

Drawn = dict[str, list[dict[str, Any]]]


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch) -> Drawn:
    """Every figure saved, by file name: per axes, its labelled lines' colours and its
    legend's texts."""
    import matplotlib.colors

    figures: Drawn = {}
    save = plots._save

    def record(fig: Any, out: str | Path) -> Path:
        figures[Path(out).name] = [
            {
                "colours": {
                    line.get_label(): matplotlib.colors.to_rgba(line.get_color())
                    for line in ax.get_lines()
                    if not line.get_label().startswith("_")
                },
                "legend": [t.get_text() for t in ax.get_legend().get_texts()],
            }
            for ax in fig.axes
        ]
        return save(fig, out)

    monkeypatch.setattr(plots, "_save", record)
    return figures


def cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    with pytest.raises(SystemExit) as info:
        app(list(args), prog_name="gcf-mesh")
    code = info.value.code
    return (code if isinstance(code, int) else 1), capsys.readouterr().out


def test_one_colour_per_robot_across_every_figure_and_the_marks_explained(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], drawn: Drawn
) -> None:
    """Issue 24: a robot's colour differed between analyze's trajectories and its e_f plot
    (and sim --plot); the path leader was not marked, the black marks not explained, and
    analyze --plot did not say which files it wrote."""
    out = tmp_path / "plots"
    code, stdout = cli(capsys, "analyze", str(V0), "--plot", str(out))
    assert code == 0
    written = [out / "trajectories.png", out / "e_f.png", out / "lyapunov.png"]
    assert stdout.splitlines()[-1] == "plot: " + ", ".join(map(str, written))
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in written)
    png = tmp_path / "sim.png"
    assert cli(capsys, "sim", str(FIG8), "--plot", str(png))[0] == 0
    xy, panel_b = drawn["trajectories.png"]
    sim_xy, sim_b = drawn["sim.png"]
    robots = ["robot 1", "robot 2", "robot 3", "robot 4"]
    leader = "robot 5 (path leader)"
    for name in [*robots, leader]:  # the same colour in analyze's figures and in sim's
        assert xy["colours"][name] == sim_xy["colours"][name], name
    for name in robots:  # and in e_f (both plots) and V, the path leader having neither
        for curves in (panel_b, sim_b, *drawn["e_f.png"], *drawn["lyapunov.png"]):
            assert curves["colours"][name] == xy["colours"][name], name
    colours = [xy["colours"][name] for name in [*robots, leader]]
    assert len(set(colours)) == 5  # no two robots share one
    for legend in (xy["legend"], sim_xy["legend"]):
        assert leader in legend
        assert "start (each robot's colour)" in legend
        assert any(t.startswith("pose (dot) and heading (arrow) at t = 0.0, ") for t in legend)


def test_robot_colours_are_the_ids_not_the_order() -> None:
    assert plots.robot_colours([5, 1, 3]) == plots.robot_colours([1, 3, 5])
    many = plots.robot_colours(range(1, 31))
    assert len(set(many.values())) == 30
