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

# The model library (examples/models/), one slice each.
for m in dubins_avoid:theta=3.14 dubins_reach:theta=3.14 air3d:psi=3.14 car4d:theta=3.14,v=1.0 pendulum: quad_vertical:; do
  name=${m%%:*}; at=${m#*:}
  $hjr solve examples/models/$name.toml --out $out/models/$name --quiet
  if [ -n "$at" ]; then
    $hjr plot $out/models/$name --axes 0,1 --at $at --out $img/model_$name.png
  else
    $hjr plot $out/models/$name --out $img/model_$name.png
  fi
done

$hjr learn examples/configs/learn_quad2d.toml --out $out/learn2d --quiet
for f in training training_closeup wind_shift disturbance_over_altitude; do cp $out/learn2d/$f.png $img/learn2d_$f.png; done

$hjr learn examples/configs/learn_quad10d.toml --out $out/learn10d --quiet
cp $out/learn10d/trajectory.png $img/learn10d_trajectory.png
cp $out/learn10d/axes.png $img/learn10d_axes.png
cp $out/learn10d/learning.png $img/learn10d_learning.png

# The fan into the corner's walls: the escape climbs above it; without it, no safe set, best
# effort, violations expected.
$hjr learn examples/configs/learn_quad10d.toml --set 'wind.direction=[-1.0, -1.0, 0.0]' --out $out/learn10d_walls --quiet
cp $out/learn10d_walls/axes.png $img/learn10d_walls_axes.png
$hjr learn examples/configs/learn_quad10d.toml --set 'wind.direction=[-1.0, -1.0, 0.0]' --set 'escape.when="never"' \
  --set run.expect_violations=true --out $out/learn10d_walls_never --quiet
cp $out/learn10d_walls_never/learning.png $img/learn10d_walls_learning.png
echo "regenerated: $(ls $img/*.png | tr '\n' ' ')"
