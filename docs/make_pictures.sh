#!/usr/bin/env bash
# The pictures of docs/shapes.md, made by `sdbd screenshot` (needs Debian's chromium; the mesh one
# needs sdbd[mesh]). Run from the repository root: bash docs/make_pictures.sh
set -euo pipefail
out=docs/shapes
work=$(mktemp -d)
mkdir -p "$out"
shot() { sdbd screenshot --width 480 --height 360 --cell 900 --count 150 "$@"; }
for spec in sphere spiky cube:n=3 rod rod:aspect=6 disc prolate oblate tetrapod helix dimer trimer trimer:angle=90; do
    name=${spec//[:=]/_}
    count=150
    case $spec in spiky|cube*|tetrapod|helix) count=60 ;; esac
    shot --shape "$spec" --count "$count" --out "$out/$name.png"
done
python - "$work" <<'PY'
import sys, trimesh
mesh = trimesh.creation.icosphere(subdivisions=4)
mesh.apply_scale([90.0, 45.0, 45.0])
mesh.export(sys.argv[1] + "/ellipsoid.stl")
PY
(cd "$work" && sdbd deposit 0.01 1 3 1 150 1 mesh --mesh ellipsoid.stl --size 90 --pile mesh.npz --quiet \
    && sdbd deposit 0.01 1 3 1 150 1 mix --species spiky:n=3 0.5 --species cube:n=3 0.5 --pile mix.npz --quiet \
    && sdbd deposit 0.01 1 3 0 400 1 logn --size-distribution 'lognormal(1,0.25)' --pile logn.npz --quiet)
sdbd screenshot --width 480 --height 360 --load "$work/mesh.npz" --out "$out/mesh_ellipsoid.png"
sdbd screenshot --width 480 --height 360 --load "$work/mix.npz" --out "$out/mixture_spiky_cube.png"
sdbd screenshot --width 480 --height 360 --load "$work/logn.npz" --out "$out/lognormal_spheres.png"
rm -rf "$work"
