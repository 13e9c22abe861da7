#!/bin/sh
# Seeds for the model_file and database fuzz targets: a tiny model (one
# training step of two 3×3 convolutions, 16-float descriptors) and its
# database of a 300 m synthetic city (25 tiles). Run from the workspace
# root with a release build: sh fuzz/seeds/make-model-and-database.sh
set -e
tmp=$(mktemp -d)
cat > "$tmp/tiny.toml" <<TOML
seed = 3
batch = 4
epoch_steps = 1
triplet_epochs = 1
trinomial_epochs = 0
validation_queries = 0
mining_pool = 0
cities = 1
out = "$tmp/tiny.safetensors"

[city]
seed = 11
style = "grid"
size = 800.0

[pairs]
tile_side = 60.0
tile_px = 32
ground_size = [32, 16]

[net]
heads = 2
pose = "full"
sat_size = [32, 32]
ground_size = [16, 32]
normalization = "image_net"

[net.backbone]
kind = "small"
layers = [{ conv = 4 }, "pool", { conv = 8 }, "pool"]
TOML
rewag=target/release/rewag
$rewag train --config "$tmp/tiny.toml"
cp "$tmp/tiny.safetensors" fuzz/seeds/model_file/tiny.safetensors
$rewag build-db --model "$tmp/tiny.safetensors" --city 5 --size-km 0.3 --out fuzz/seeds/database/tiny.db.safetensors
rm -rf "$tmp"
