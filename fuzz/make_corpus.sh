#!/usr/bin/env bash
# Writes the seed corpus fuzz/corpus/<target>/: femo's own writers (fuzz_make_seeds), nibabel's
# NIfTI, 3D Slicer markups and .seg.nrrd written by hand to their published layouts, and the
# data files femo ships (tissue table, Cole-Cole table, poses, fat presets, a pipeline).
# Usage: fuzz/make_corpus.sh [BUILD]   (BUILD: the ordinary build folder, default build/)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-$root/build}
out=$root/fuzz/corpus
cmake --build "$build" --target fuzz_make_seeds > /dev/null  # not in the default build
rm -rf "$out"
"$build/fuzz/fuzz_make_seeds" "$out"
mkdir -p "$out"/{tissues,colecole,pipeline,pose,strokes}
cp "$root/libfemo/data/tissues.json" "$out/tissues/"
cp "$root/libfemo/data/gabriel1996-colecole.tsv" "$out/colecole/"
for f in "$root"/libfemo/data/fetal_poses/*.json; do cp "$f" "$out/pose/"; done
for p in average slim abdomen; do cp "$root/libfemo/data/fat_presets/$p.json" "$out/strokes/"; done
cp "$root/pipelines/default.json" "$root/pipelines/mri-31wg-breech.json" "$out/pipeline/"
cat > "$out/pose/ik-targets.json" <<'JSON'
{"targets": {"hand_l": [10.0, -20.0, 950.0], "head": [0.0, -40.0, 900.0]}}
JSON
cat > "$out/landmarks/slicer.mrk.json" <<'JSON'
{"@schema": "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/Schema/markups-schema-v1.0.3.json#",
 "markups": [{"type": "Fiducial", "coordinateSystem": "LPS", "coordinateUnits": "mm",
   "controlPoints": [
     {"label": "femoral_head_left", "position": [80.0, 10.0, 900.0]},
     {"label": "femoral_head_right", "position": [-80.0, 10.0, 900.0]},
     {"label": "l3_l4_disc", "position": [0.0, 60.0, 1010.0]}]}]}
JSON
/usr/bin/python3 - "$out" <<'PY'
import gzip, sys
import numpy as np
import nibabel as nib
out = sys.argv[1]
a = np.zeros((5, 4, 3), dtype=np.int16)
a[1:4, 1:3, :] = 3
a[2, 2, 1] = 7
aff = np.diag([-1.0, -1.0, 4.0, 1.0])
nib.save(nib.Nifti1Image(a, aff), f"{out}/nifti/nibabel-int16.nii")
nib.save(nib.Nifti1Image(a.astype(np.uint8), aff), f"{out}/nifti/nibabel-uint8.nii.gz")
# A two-layer 3D Slicer segmentation (.seg.nrrd: the layers as the first, list axis).
layers = np.zeros((2, 4, 3, 2), dtype=np.uint8)
layers[0, 1:3, 1:2, :] = 1
layers[1, 2:4, 1:3, 1] = 2
header = ("NRRD0004\ntype: unsigned char\ndimension: 4\nspace: left-posterior-superior\n"
          "sizes: 2 4 3 2\nspace directions: none (1,0,0) (0,1,0) (0,0,4)\n"
          "kinds: list domain domain domain\nencoding: gzip\nspace origin: (0,0,0)\n"
          "Segment0_ID:=uterus\nSegment0_LabelValue:=1\nSegment0_Layer:=0\n"
          "Segment1_ID:=placenta\nSegment1_LabelValue:=2\nSegment1_Layer:=1\n\n")
with open(f"{out}/nrrd/segmentation.seg.nrrd", "wb") as f:
    f.write(header.encode() + gzip.compress(layers.tobytes(order="F"), mtime=0))
PY
find "$out" -type f | wc -l
du -sh "$out"
