#!/usr/bin/env python3
"""Writes libfemo/data/fat_presets/*.json: the fat presets of `femo fat`.

Each region (abdomen, back, hips, thighs, arms, chest) gets a grid of overlapping Wendland
strokes cast from the maternal landmarks, so that the layer grows evenly over the region; a
preset sets one amplitude per region. GAIN is the region's median growth per mm of amplitude,
measured on femo's default body (`femo fat body --preset NAME --no-settle`, report.json
thickness_mm), so that the amplitude is (aim - base) / GAIN. Re-run after changing the grids:
    python3 scripts/fat_presets.py
"""
import json
import math
import os

SOURCES = [
    "Anterior abdominal skin + subcutaneous fat of pregnant women by ultrasound: about 11 +- 5 mm "
    "in the third trimester, median about 15 mm at 18-22 weeks (Suresh et al., Aust. N. Z. J. "
    "Obstet. Gynaecol. 52, 2012; Kinoshita & Itoh, Gynecol. Obstet. Invest. 61, 2006)",
    "Regional pattern of subcutaneous adipose tissue in women by standardised ultrasound "
    "(Stoerchle et al., 'Standardized ultrasound measurement of subcutaneous fat patterning', "
    "Ultrasound Med. Biol. 43, 2017): thickest at the lower abdomen, hips and thighs, thinner at "
    "the back and arms (the gynoid, gluteofemoral pattern of women)",
]
NOTE = ("Aims are skin + fat (the measured layer), median over the region; the report's "
        "thickness_mm gives what the preset reaches on the body it is applied to.")
# Median growth of each region per mm of stroke amplitude on the default body (measured).
GAIN = {"abdomen": 0.97, "back": 0.95, "hips": 0.79, "thighs": 0.95, "arms": 1.0, "chest": 0.96}


def ray(landmark, off, toward, r, a, hit=None):
    d = {"landmark": landmark, "offset_mm": off, "toward": toward, "radius_mm": r, "alpha_mm": a}
    if hit:
        d["hit"] = hit
    return d


def ring(landmark, zs, degrees, r, a, hit=None, off_xy=(0.0, 0.0)):
    """Strokes cast from the landmark (plus off_xy and each z offset) in the horizontal
    directions at the given angles (0 = anterior, -y; 90 = left, +x; 180 = posterior)."""
    out = []
    for z in zs:
        for deg in degrees:
            t = math.radians(deg)
            out.append(ray(landmark, [off_xy[0], off_xy[1], z],
                           [round(math.sin(t), 4), round(-math.cos(t), 4), 0], r, a, hit))
    return out


def region_strokes(region, a):
    """The stroke grid of a region, amplitude a (mm): centres about 80 mm apart, supports of
    110-130 mm, so that the sum of the Wendland profiles is nearly flat inside the region."""
    if a == 0:
        return []
    if region == "abdomen":
        return ring("l3_l4_disc", (-120, -40, 40, 120, 200), (-60, -30, 0, 30, 60), 120, a)
    if region == "back":
        return ring("l3_l4_disc", (40, 120, 200, 280, 360), (140, 160, 200, 220), 120, a)
    if region == "hips":
        return ring("l3_l4_disc", (-200, -130, -60), range(60, 301, 30), 120, a)
    if region == "chest":
        return ring("l3_l4_disc", (220, 300, 380), (-60, -30, 0, 30, 60), 110, a)
    out = []
    for side, sx in (("femoral_head_left", 1), ("femoral_head_right", -1)):
        if region == "thighs":
            out += ring(side, (-140, -220, -300, -380), range(0, 360, 45), 110, a)
        if region == "arms":
            # The arm's outer side (the last crossing out of the body, laterally); the wide
            # support wraps the stroke around the arm.
            out += ring("l3_l4_disc", (0, 80, 160, 240, 320), (90 * sx,), 220, a, "last")
    return out


ANCHORS = [{"landmark": "l3_l4_disc", "toward": [0, 1, 0], "radius_mm": 25,
            "note": "posterior midline over the lumbar spine: the skin stays attached"}]

AVERAGE = {"abdomen": 13, "back": 9, "hips": 18, "thighs": 14, "arms": 10, "chest": 12}
PRESETS = {
    "slim": ("Lean: a thin layer everywhere, a slight gynoid pattern", 4.0,
             {"abdomen": 7, "back": 5, "hips": 9, "thighs": 7, "arms": 5, "chest": 6}),
    "average": ("Average pregnant woman: the abdomen at the third-trimester and mid-pregnancy "
                "figures, gynoid hips and thighs", 8.0, AVERAGE),
    "obese": ("Obese (BMI >= 30): a thick layer, abdominal and gluteofemoral", 16.0,
              {"abdomen": 30, "back": 20, "hips": 32, "thighs": 26, "arms": 22, "chest": 22}),
}
for region, extra in (("abdomen", 9), ("back", 7), ("hips", 10), ("thighs", 8), ("arms", 6),
                      ("chest", 6)):
    aims = dict(AVERAGE)
    aims[region] += extra
    PRESETS[region] = ("Average, with the %s emphasised" % region, 8.0, aims)

here = os.path.dirname(os.path.abspath(__file__))
out = os.path.join(here, "..", "libfemo", "data", "fat_presets")
for name, (desc, base, aims) in PRESETS.items():
    strokes = []
    for region, aim in aims.items():
        strokes += region_strokes(region, round(max(0.0, aim - base) / GAIN[region], 2))
    j = {"name": name, "description": desc, "base_thickness_mm": base, "aims_mm": aims,
         "sources": SOURCES, "note": NOTE, "strokes": strokes, "anchors": ANCHORS}
    with open(os.path.join(out, name + ".json"), "w") as f:
        json.dump(j, f, indent=1)
        f.write("\n")
