#!/bin/sh
# Regenerates every figure the README shows from the current code: `sh examples/images/regenerate.sh`
# from anywhere in the repository (release build; about 1.5 minutes on 2 cores once built). The solves and
# runs behind them land in out/images/ (ignored by git).
set -e
cd "$(dirname "$0")/../.."
cargo build --release -q -p hjr-cli
hjr=target/release/hjr
out=out/images
img=examples/images

$hjr solve examples/configs/quad2d.toml --out $out/quad2d --quiet
$hjr plot $out/quad2d --out $img/quad2d.png
$hjr verify $out/quad2d --horizon 3 --plot $img/verify_quad2d.png
$hjr solve examples/configs/quad2d_gp.toml --out $out/quad2d_gp --quiet
$hjr plot $out/quad2d_gp --out $img/quad2d_gp.png

for c in reach_avoid moving_target time_varying forward; do
  $hjr solve examples/configs/$c.toml --out $out/$c --quiet
  $hjr plot $out/$c --out $img/$c.png
done
$hjr verify $out/reach_avoid --horizon 3 --plot $img/verify_reach_avoid.png

$hjr learn examples/configs/learn_quad2d.toml --out $out/learn2d --quiet
for f in training training_closeup wind_shift; do cp $out/learn2d/$f.png $img/learn2d_$f.png; done

$hjr learn examples/configs/learn_quad10d.toml --out $out/learn10d --quiet
cp $out/learn10d/trajectory.png $img/learn10d_trajectory.png
cp $out/learn10d/axes.png $img/learn10d_axes.png
echo "regenerated: $(ls $img/*.png | tr '\n' ' ')"
