"""design.md for a design's answer: the recommendation in SI units, and the MuJoCo media of the recommended
optimum (a video and its first frame, or the renderer's refusal said in one line; a Rerun recording)."""

from mjhop.model.design import Design
from mjhop.model.params import TRANSMISSIONS, HopperParams, Units
from mjhop.present import design_report
from mjhop.studies.recommend import DesignAnswer, Recommendation, optimum_si


def test_the_report_shows_the_recommended_optimum_with_its_media(coarse_solution, tmp_path):
    units = Units(5.0, 0.5, 9.81)
    design = Design.from_params(HopperParams(transmission=TRANSMISSIONS["frictionless"]), units)
    optimum = optimum_si(coarse_solution, units, accurate=True, mujoco_apex_error=0.0)
    answer = DesignAnswer(
        design, {"pea-el": optimum}, (Recommendation("el", "PEA", 0.25, "optima"),), {"pea-el": coarse_solution}
    )
    assert design_report.recommended(answer) == ["pea-el"]
    text = design_report.write(tmp_path, answer, hops=1).read_text()
    assert "| el (positive electrical energy) | PEA | +25.0% | optima |" in text
    assert f"{optimum.energy_per_hop_j:.4g}" in text
    assert (tmp_path / "media" / f"{coarse_solution.name}.rrd").stat().st_size > 0
    assert (tmp_path / "figures" / "motions.png").stat().st_size > 0 and "](figures/motions.png)" in text
    video = tmp_path / "media" / f"{coarse_solution.name}.mp4"
    assert (video.exists() and video.stat().st_size > 0 and f"]({'media/' + video.name})" in text) or (
        "videos skipped" in text
    )
