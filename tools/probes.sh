#!/bin/bash
# What bad input gets: runs each probe and prints a Markdown table of the
# command, its exit code and the first line of its message (#22).
#   tools/probes.sh [path/to/rewag] > docs/probes.md
set -u
REWAG=${1:-target/release/rewag}
M=models/synthetic-bins16-120m.safetensors
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
# Fixtures: a small database of city 7, a damaged copy, a sequence CSV
# with a missing image, one with a header only, a file where a folder goes.
"$REWAG" build-db --model $M --city 7 --size-km 0.6 --out "$T/c7.db" > /dev/null 2>&1
head -c 2000 "$T/c7.db" > "$T/short.db"
cp "$T/c7.db" "$T/random.db"
printf '%s' "$(head -c 3000 /dev/urandom | base64 -w0 | head -c 3000)" |
    dd of="$T/random.db" bs=1 seek=$(( $(stat -c %s "$T/c7.db") - 3500 )) conv=notrunc 2> /dev/null
printf 'timestamp,image,lat,lon,heading,odom_east,odom_north\n' > "$T/empty.csv"
printf 'timestamp,image,lat,lon,heading,odom_east,odom_north\n0,missing.png,41.87,-87.62,0,0,0\n' > "$T/missing.csv"
touch "$T/a-file"
# A sequence recorded at 0° N 0° E (images present), far from city 7.
for k in 0 1; do cp docs/view90.png "$T/$k.png"; done
printf 'timestamp,image,lat,lon,heading,odom_east,odom_north\n0,0.png,0,0,0,0,0\n1,1.png,0.0001,0,0,0,11\n' > "$T/elsewhere.csv"
TIFF=../shared/data/geotiff/cogeo.tif
L="localize --model $M --db $T/c7.db"
probes=(
  "$L --city 8 --size-km 0.6 --prior-offset 0,0 --sigma 100 --out $T/o"
  "$L --city 7 --size-km 1 --prior-offset 0,0 --sigma 100 --out $T/o"
  "$L --city 7 --size-km 0.6 --prior-offset 1e9,0 --sigma 100 --out $T/o"
  "$L --city 7 --size-km 0.6 --prior-offset 0,0 --odometry-sigma nan --out $T/o"
  "$L --city 7 --size-km 0.6 --prior-offset 0,0 --odometry-sigma -1 --out $T/o"
  "$L --city 7 --size-km 0.6 --prior-offset 0,0 --compass-sigma nan --out $T/o"
  "$L --city 7 --size-km 0.6 --prior-offset 0,0 --mount-yaw nan --out $T/o"
  "$L --city 7 --size-km 0.6 --prior-offset 0,0 --fov 0 --out $T/o"
  "$L --city 7 --size-km 0.6 --prior-offset 0,0 --fov 400 --out $T/o"
  "$L --city 7 --sequence $T/missing.csv --uniform --out $T/o"
  "$L --sequence $T/missing.csv --frames 10 --uniform --out $T/o"
  "$L --sequence $T/empty.csv --uniform --out $T/o"
  "$L --sequence $T/missing.csv --uniform --out $T/o"
  "$L --sequence $T/elsewhere.csv --uniform --out $T/o"
  "$L --city 7 --size-km 0.6 --uniform --particles 10000000000 --out $T/o"
  "$L --city 7 --size-km 0.6 --uniform --out $T/a-file"
  "localize --model $M --db $T/short.db --city 7 --size-km 0.6 --uniform --out $T/o"
  "localize --model $M --db $T/random.db --city 7 --size-km 0.6 --uniform --out $T/o"
  "build-db --model $M --city 7 --tile-px 0 --out $T/x.db"
  "build-db --model $M --city 7 --batch 0 --out $T/x.db"
  "build-db --model $M --city 7 --out $T"
  "build-db --model $M --geotiff $TIFF --origin 10,10 --extent 300,300 --out $T/g.db"
  "demo --frames 0"
  "demo --model $T/a-file"
  "calibrate --model $M --fov 0"
)
echo "| command | exit | first line of the message |"
echo "|---|---|---|"
for p in "${probes[@]}"; do
  # shellcheck disable=SC2086
  msg=$(RUST_BACKTRACE=1 "$REWAG" $p 2>&1 > /dev/null)
  rc=$?
  first=$(printf '%s\n' "$msg" | grep -i -m1 '^error' || printf '%s\n' "$msg" | grep -v '^\s*$' | head -1)
  first=${first//$T/TMP}
  first=${first//|/\\|}
  echo "| \`rewag ${p//$T/TMP}\` | $rc | $first |"
done
