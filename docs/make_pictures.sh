#!/usr/bin/env bash
# The pictures of docs/shapes.md, made by `sdbd screenshot` (needs Debian's chromium; the mesh one
# needs sdbd[mesh]). Run from the repository root: bash docs/make_pictures.sh (existing pictures
# are kept; delete one to make it again).
set -euo pipefail
out=docs/shapes
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$out"
for spec in sphere spiky cube:n=3 rod rod:aspect=6 disc prolate oblate tetrapod helix dimer trimer trimer:angle=90; do
    file="$out/${spec//[:=]/_}.png"
    [ -e "$file" ] && continue
    count=150 cell=900
    case $spec in spiky|cube*|tetrapod|helix|rod:aspect=6) count=60 cell=1200 ;; esac
    sdbd screenshot --width 480 --height 360 --cell "$cell" --count "$count" --shape "$spec" --out "$file"
done
python - "$work" <<'PY'
import sys, trimesh
mesh = trimesh.creation.icosphere(subdivisions=4)
mesh.apply_scale([90.0, 45.0, 45.0])
mesh.export(sys.argv[1] + "/ellipsoid.stl")
PY
printf 'nx: 10\nny: 10\ndx: 120\ndy: 120\n' > "$work/input"  # a 1200 x 1200 cell
(cd "$work" && sdbd deposit 0.01 1 3 1 150 1 mesh --mesh ellipsoid.stl --size 90 --pile mesh.npz --quiet \
    && sdbd deposit 0.01 1 3 1 150 1 mix --species spiky:n=3 0.5 --species cube:n=3 0.5 --pile mix.npz --quiet \
    && sdbd deposit 0.01 1 3 0 600 1 logn --size-distribution 'lognormal(1,0.25)' --pile logn.npz --quiet)
[ -e "$out/mesh_ellipsoid.png" ] || sdbd screenshot --width 480 --height 360 --load "$work/mesh.npz" --out "$out/mesh_ellipsoid.png"
[ -e "$out/mixture_spiky_cube.png" ] || sdbd screenshot --width 480 --height 360 --load "$work/mix.npz" --colour species --out "$out/mixture_spiky_cube.png"
[ -e "$out/lognormal_spheres.png" ] || sdbd screenshot --width 480 --height 360 --load "$work/logn.npz" --out "$out/lognormal_spheres.png"
