//! `rewag eval retrieval`: recall of each model over every tile of a
//! held-out city, and the figures a person judges a matcher by (one query
//! beside its best tiles; its similarity over the city).

use super::{model_or_default, EvalArgs, RetrievalViews};
use crate::db::load_model;
use anyhow::{Context, Result};
use rewag_eval::{HeldOutCity, Settings};
use rewag_localize::figures::{self, retrieval::Candidate};
use rewag_net::Model;
use rewag_train::eval;
use rewag_world::{Camera, Condition};

/// Recall of each model on every tile of a city (the held-out organic one
/// unless `--retrieval-seed` and friends say otherwise). Each candidate
/// tile is scored at the query's true heading and, for pose-aware models,
/// the best of an N × N grid of in-tile offsets (`--retrieval-offsets`,
/// 3 by default; see `rewag_train::eval`).
pub(super) fn run(a: &EvalArgs, main: &Model, settings: &Settings) -> Result<()> {
    // Every model is measured on the main model's cells, each on tiles of
    // the side it was trained on.
    let tiling = settings.tiling(main)?;
    let tiling_of = |model: &Model| {
        rewag_eval::tiling_for(model, settings.tiling_asked(model).0, Some(tiling.stride))
    };
    let city_for = |tiling| {
        HeldOutCity::new(
            a.retrieval_seed,
            a.retrieval_style,
            a.retrieval_size_km * 1000.0,
            tiling,
        )
    };
    let test = city_for(tiling)?;
    let grid = &test.grid;
    let mut models = vec![("pose-aware".to_string(), main.clone())];
    // The shipped no-pose model when it is there; the others when asked
    // for (and then they must load).
    let nopose = model_or_default(&a.nopose_model, "synthetic-small-nopose.safetensors");
    let nopose = (a.nopose_model.is_some() || nopose.exists()).then_some(nopose);
    // A comparison that is a model already in the table (the same
    // weights, as `--nopose-model M` beside `--model M`) is said, not
    // measured again.
    let mut skipped = Vec::new();
    for (name, path) in [
        ("no pose", nopose),
        ("heading only", a.heading_model.clone()),
        ("no Fancy PCA", a.no_pca_model.clone()),
    ] {
        if let Some(p) = path {
            let model = load_model(&p)?;
            let hash = model.hash();
            match models.iter().find(|(_, m)| m.hash() == hash) {
                Some((same, _)) => skipped.push(format!("{name} is the {same} model")),
                None => models.push((name.to_string(), model)),
            }
        }
    }
    let top = rewag_train::eval::top_one_percent(grid.len());
    let drive_poses = match a.retrieval_views {
        RetrievalViews::Random => None,
        RetrievalViews::Drives => Some(test.drive_poses(a.queries)?),
    };
    println!(
        "{} city seed {}, {} km: {} tiles of {} m{} (1% = {top} tile{}), {} view{}{} at {}° FOV; pose-aware tiles at the best of {n}×{n} offsets",
        format!("{:?}", a.retrieval_style).to_lowercase(),
        a.retrieval_seed,
        a.retrieval_size_km,
        grid.len(),
        tiling.side,
        if tiling.stride == tiling.side {
            String::new()
        } else {
            format!(" every {} m", tiling.stride)
        },
        if top == 1 { "" } else { "s" },
        a.queries,
        if a.queries == 1 { "" } else { "s" },
        if drive_poses.is_some() {
            " along drives"
        } else {
            ""
        },
        a.retrieval_fov,
        n = a.retrieval_offsets
    );
    if !skipped.is_empty() {
        println!("not measured twice: {}", skipped.join("; "));
    }
    println!(
        "| model | condition | recall@1 | recall@5 | recall@1% | hit rate | recall@1%, true tile centred on a road / not | offset span | tiles beaten | true tile in the bottom half: all / pose near its edge |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut wrote = String::new();
    for (k, (name, model)) in models.iter().enumerate() {
        let other;
        let own = tiling_of(model)?;
        let test = if own == tiling {
            &test
        } else {
            other = city_for(own)?;
            &other
        };
        let tiles = test.tiles(model);
        if k == 0 {
            wrote = figures(a, test, model, &tiles)?;
        }
        for &condition in &a.retrieval_condition {
            let setting = (a.retrieval_fov, condition, usize::from(a.retrieval_offsets));
            let r = match &drive_poses {
                None => test.recall(model, &tiles, a.queries, setting, 2024),
                Some(poses) => test.recall_at(model, &tiles, poses, setting),
            };
            // Near: within a tenth of a tile of the true tile's edge.
            let near = match r.bottom_half_near_edge {
                Some(b) => format!("{:.1}% ({:.0}% of views)", 100.0 * b, 100.0 * r.near_edge),
                None => "– (no view near)".to_string(),
            };
            println!(
                "| {name} | {condition} | {:.1}% | {:.1}% | {:.1}% | {:.1}% | {:.1}% / {:.1}% | {:.1e} | {:.1}% | {:.1}% / {near} |",
                100.0 * r.r1,
                100.0 * r.r5,
                100.0 * r.r1pct,
                100.0 * r.hit,
                100.0 * r.r1pct_road_centred,
                100.0 * r.r1pct_off_road_centred,
                r.offset_span,
                100.0 * r.beaten,
                100.0 * r.bottom_half
            );
        }
    }
    println!("{wrote}");
    Ok(())
}

/// The retrieval figures of the first query (the first of the table's
/// runs, in its first condition) for the main model, into `--out`:
/// retrieval.png (the query, its five best tiles and its true tile) and
/// similarity.png (its score for every tile over the city map). Returns
/// the line that names them.
fn figures(a: &EvalArgs, test: &HeldOutCity, model: &Model, tiles: &[f32]) -> Result<String> {
    use rand::SeedableRng;
    crate::args::writable_folder(&a.out)?;
    let grid = &test.grid;
    let condition = a.retrieval_condition[0];
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(2024);
    let (p, truth, heading) = (0..1000)
        .find_map(|_| eval::road_query(&test.city, grid, &mut rng))
        .context("no road pose inside the grid")?;
    let [h, w] = model.config.ground_size;
    let camera =
        |w: usize, h: usize| Camera::street(p, heading, a.retrieval_fov, w as u32, h as u32);
    let view = rewag_net::preprocess::ground_view(
        test.city.view(&camera(w, h), condition),
        a.retrieval_fov,
        &model.config,
    );
    let offsets = eval::tile_offsets(grid, usize::from(a.retrieval_offsets));
    let scorer = model.frame_scorer(&view, a.retrieval_fov);
    let q = eval::score_query(model, grid, tiles, &scorer, heading, truth, &offsets);
    let mut order: Vec<usize> = (0..q.scores.len()).collect();
    order.sort_by(|&x, &y| q.scores[y].total_cmp(&q.scores[x]));
    let ti = grid.index(truth.tile).context("the true tile")?;
    let rank_of = |t: usize| order.iter().position(|&o| o == t).unwrap_or(0) + 1;
    let candidate = |t: usize| -> Result<Candidate> {
        let id = grid.tile(t).context("tile index")?;
        Ok(Candidate {
            image: test.city.tile(grid, id, 180, Condition::Sunny),
            rank: rank_of(t),
            score: q.scores[t],
            is_truth: t == ti,
        })
    };
    let best: Vec<Candidate> = order
        .iter()
        .take(5)
        .map(|&t| candidate(t))
        .collect::<Result<_>>()?;
    // The view as the network sees it, and beside it at 8× for the eye.
    let display = test.city.view(&camera(w * 8, h * 8), condition);
    let title = format!(
        "query: a {}° {condition} view at heading {:.0}° (the network sees it at {w} × {h}); true tile rank {} of {}",
        a.retrieval_fov,
        heading.to_degrees(),
        rank_of(ti),
        grid.len()
    );
    let panel = figures::retrieval::panel(&display, &title, &best, &candidate(ti)?);
    let map = crate::localize::city_map(&test.city, grid, 1024);
    let caption = format!(
        "similarity of one {}° {condition} view to each tile (best of {n}×{n} offsets)",
        a.retrieval_fov,
        n = a.retrieval_offsets
    );
    let heat = figures::similarity(&map, grid, &q.scores, Some(p), &caption);
    for (name, img) in [("retrieval.png", &panel), ("similarity.png", &heat)] {
        let path = a.out.join(name);
        crate::localize::save_figure(&path, img)?;
    }
    Ok(format!(
        "figures: {} and {}",
        a.out.join("retrieval.png").display(),
        a.out.join("similarity.png").display()
    ))
}
