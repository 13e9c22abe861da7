//! The glue between filter, network and database: each particle is scored
//! at its own tile and in-tile offset exactly as the full network would
//! score that pose; particles off the database count as outside; the
//! track files are well-formed.

use burn::tensor::Device;
use rewag_data::sources::CitySource;
use rewag_db::{build, BuildOptions, Database};
use rewag_filter::{FilterConfig, Initialization, MeasurementModel, Particles, SimilarityModel};
use rewag_geo::{Enu, Odometry, SearchArea, TileGrid};
use rewag_localize::{output, Buffers, FrameInput, Localizer, LocalizerConfig, TileMeasurement};
use rewag_net::{Model, NetConfig};
use rewag_world::{Camera, City, CityConfig, Condition, Style};

fn setup(dir: &std::path::Path) -> (City, Model, Database) {
    setup_with_stride(dir, 60.0)
}

fn setup_with_stride(dir: &std::path::Path, stride: f64) -> (City, Model, Database) {
    setup_with(dir, stride, 0)
}

/// A 480 m × 360 m database of 60 m tiles centred every `stride` metres,
/// of a model with `heading_bins`.
fn setup_with(dir: &std::path::Path, stride: f64, heading_bins: usize) -> (City, Model, Database) {
    let config = NetConfig {
        heading_bins,
        ..NetConfig::tiny()
    };
    setup_model(dir, stride, config)
}

/// [`setup_with`] for a model of any architecture.
fn setup_model(dir: &std::path::Path, stride: f64, config: NetConfig) -> (City, Model, Database) {
    let city = City::new(CityConfig {
        seed: 8,
        style: Style::Organic,
        size: 800.0,
        origin: None,
    })
    .unwrap();
    let model = Model::new(config, &Device::flex(), 3).unwrap();
    let db = database(&dir.join("db.safetensors"), &city, &model, stride);
    (city, model, db)
}

/// The 480 m × 360 m database of `model` of 60 m tiles every `stride` metres.
fn database(path: &std::path::Path, city: &City, model: &Model, stride: f64) -> Database {
    let area = SearchArea::in_frame(*city.frame(), Enu::new(-240.0, -180.0), 480.0, 360.0).unwrap();
    let grid = TileGrid::with_stride(area, 60.0, stride).unwrap();
    build(
        path,
        model,
        &mut CitySource { city },
        grid,
        BuildOptions {
            tile_px: 32,
            batch: 20,
        },
        |_| {},
    )
    .unwrap()
}

/// An ensemble's database and measurement score each particle with its
/// members' mean: each member's score from its own database, turns
/// blended, own headings.
#[test]
fn an_ensemble_scores_each_particle_with_its_members_mean() {
    let dir = tempfile::tempdir().unwrap();
    let config = NetConfig {
        heading_bins: 8,
        turn_blend: true,
        ..NetConfig::tiny()
    };
    let (city, a, db_a) = setup_model(dir.path(), 60.0, config.clone());
    let b = Model::new(config, &Device::flex(), 4).unwrap();
    let db_b = database(&dir.path().join("b.safetensors"), &city, &b, 60.0);
    let pair = Model::ensemble(vec![a.clone(), b.clone()]).unwrap();
    let db = database(&dir.path().join("pair.safetensors"), &city, &pair, 60.0);
    assert_eq!(db.meta().dim, 2 * db_a.meta().dim);
    assert!(
        db.check_model(&a).is_err(),
        "a member's database is not the ensemble's"
    );
    let positions: Vec<Enu> = (0..40)
        .map(|i| Enu::new(-250.0 + 13.0 * i as f64, -170.0 + 9.0 * i as f64))
        .collect();
    let headings: Vec<f64> = (0..positions.len()).map(|i| 0.7 * i as f64).collect();
    let particles = Particles::from_positions(&positions, Some(headings));
    let img = city.view(
        &Camera::street(Enu::new(10.0, 5.0), 1.0, 90.0, 32, 16),
        Condition::Sunny,
    );
    let similarities = |model: &Model, db: &Database| -> Vec<f32> {
        let scorer = model.frame_scorer(&img, 90.0);
        let mut buffers = Buffers::default();
        let mut m = TileMeasurement::new(
            db,
            &scorer,
            None,
            SimilarityModel::Gaussian { sigma: 0.1 },
            &mut buffers,
        );
        m.blend_turns = true;
        let mut out = vec![0.0; positions.len()];
        m.log_likelihoods(&particles, &mut out);
        buffers.similarities
    };
    let (sa, sb, s) = (
        similarities(&a, &db_a),
        similarities(&b, &db_b),
        similarities(&pair, &db),
    );
    let mut inside = 0;
    for i in 0..positions.len() {
        if s[i].is_nan() {
            assert!(sa[i].is_nan() && sb[i].is_nan(), "particle {i}");
            continue;
        }
        inside += 1;
        let mean = (sa[i] + sb[i]) / 2.0;
        assert!(
            (s[i] - mean).abs() < 1e-5,
            "particle {i}: {} against {mean}",
            s[i]
        );
    }
    assert!(
        inside > 20 && inside < positions.len(),
        "{inside} particles inside"
    );
}

#[test]
fn particles_are_scored_at_their_tile_and_offset() {
    let dir = tempfile::tempdir().unwrap();
    let (city, model, db) = setup(dir.path());
    scored_at_tile_and_offset(&city, &model, &db, 0.5, false);
    scored_at_tile_and_offset(&city, &model, &db, 0.5, true);
}

/// With heading bins each particle is scored against the turn of its tile
/// nearest its heading, in that turn's axes, shared heading or its own.
#[test]
fn with_heading_bins_particles_are_scored_in_the_nearest_turn() {
    let dir = tempfile::tempdir().unwrap();
    let (city, model, db) = setup_with(dir.path(), 60.0, 8);
    assert_eq!(db.meta().turns, 8);
    scored_at_tile_and_offset(&city, &model, &db, 0.5, false);
    scored_at_tile_and_offset(&city, &model, &db, 0.5, true);
}

/// Blending turns (`NetConfig::turn_blend`), each particle's score is the
/// weighed sum of its scores in the two turns either side of its heading.
#[test]
fn blending_turns_particles_are_scored_in_the_two_turns_about_their_heading() {
    let dir = tempfile::tempdir().unwrap();
    let (city, mut model, db) = setup_with(dir.path(), 60.0, 8);
    model.config.turn_blend = true;
    scored_at_tile_and_offset(&city, &model, &db, 0.5, false);
    scored_at_tile_and_offset(&city, &model, &db, 0.5, true);
}

#[test]
fn with_overlapping_tiles_particles_are_scored_at_the_nearest_centre() {
    let dir = tempfile::tempdir().unwrap();
    let (city, model, db) = setup_with_stride(dir.path(), 30.0);
    assert_eq!(db.len(), 16 * 12);
    // Each stored descriptor is that of the 60 m square around its centre.
    let grid = *db.grid();
    let px = 32;
    for index in [0, 77, 191] {
        let tile = grid.tile(index).unwrap();
        let image = city.square(grid.centre(tile), 60.0, px, Condition::Sunny);
        let want = model.tile_descriptors(&[&image]);
        let got = db.descriptor(index).unwrap();
        let diff = want
            .iter()
            .zip(got)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(diff < 1e-5, "tile {index}: descriptors differ by {diff}");
    }
    scored_at_tile_and_offset(&city, &model, &db, 0.25, false);
}

/// The ground branch's pass over one street view of `city` (at (10, 5),
/// heading 1 rad).
fn one_frame(city: &City, model: &Model) -> rewag_net::GroundFrame {
    let img = city.view(
        &Camera::street(Enu::new(10.0, 5.0), 1.0, 90.0, 32, 16),
        Condition::Sunny,
    );
    model.view_frame(&img, 90.0)
}

/// Every particle inside the database is scored, through the shortcut, as
/// the network scores its pose in its tile, at most `reach` (normalized)
/// from that tile's centre; particles outside get NaN and the floor. With
/// `own_headings` each particle has its own heading, else they share one.
fn scored_at_tile_and_offset(
    city: &City,
    model: &Model,
    db: &Database,
    reach: f64,
    own_headings: bool,
) {
    let c = &model.config;
    let frame = one_frame(city, model);
    let scorer = rewag_net::shortcut::FrameScorer::new(model.pose_basis(&frame));
    let heading = 1.0f64;
    let positions = [
        Enu::new(-239.0, 179.0),
        Enu::new(0.0, 0.0),
        Enu::new(17.3, -44.1),
        Enu::new(200.0, -170.0),
        Enu::new(1000.0, 0.0),
        Enu::new(0.0, -181.0),
    ];
    // Own headings all round the compass, crossing bin edges.
    let headings: Vec<f64> = (0..positions.len())
        .map(|i| heading + 1.3 * i as f64)
        .collect();
    let particles = Particles::from_positions(&positions, own_headings.then(|| headings.clone()));
    let mut buffers = Buffers::default();
    let mut m = TileMeasurement::new(
        db,
        &scorer,
        (!own_headings).then_some(heading),
        SimilarityModel::Gaussian { sigma: 0.1 },
        &mut buffers,
    );
    m.blend_turns = c.turn_blend;
    let mut out = vec![0.0; positions.len()];
    m.log_likelihoods(&particles, &mut out);
    let grid = db.grid();
    // How far blending moves a score from the nearest turn's.
    let mut blend_moved = 0.0f32;
    for (i, p) in positions.iter().enumerate() {
        let got = buffers.similarities[i];
        match grid.locate(*p) {
            None => {
                assert!(got.is_nan(), "particle {i} off the database is NaN");
                assert!(out[i].is_finite() && out[i] < 0.0, "…and scored as outside");
            }
            Some(loc) => {
                assert!(
                    loc.offset.dx.abs() <= reach && loc.offset.dy.abs() <= reach,
                    "particle {i}: {loc:?}"
                );
                let psi = if own_headings { headings[i] } else { heading };
                let index = grid.index(loc.tile).unwrap();
                // The network's score in one turn of the tile.
                let in_turn = |pose: rewag_net::turn::TilePose| {
                    let u = c.pose.encode(pose.heading, pose.dx, pose.dy);
                    let g = model.ground_at_poses(&frame, model.pose_tensor(&[u]));
                    let g = g.into_data();
                    let s = db.row(index * db.meta().turns + pose.bin).unwrap();
                    let g = g.as_slice::<f32>().unwrap();
                    g.iter().zip(s).map(|(a, b)| a * b).sum::<f32>()
                };
                let [(near, w_near), (next, w_next)] = rewag_net::turn::bracketing_poses(
                    c.heading_bins,
                    psi,
                    loc.offset.dx,
                    loc.offset.dy,
                );
                let want = if c.turn_blend {
                    let blended = w_near * in_turn(near) + w_next * in_turn(next);
                    blend_moved = blend_moved.max((blended - in_turn(near)).abs());
                    blended
                } else {
                    in_turn(near)
                };
                assert!(
                    (got - want).abs() < 1e-4,
                    "particle {i}: shortcut {got}, network {want}"
                );
            }
        }
    }
    assert!(buffers.similarities[4].is_nan() && buffers.similarities[5].is_nan());
    // Blending must be what the comparison above saw, not the nearest turn alone.
    assert!(
        !c.turn_blend || blend_moved > 1e-3,
        "blending moved no score from the nearest turn's: {blend_moved}"
    );
}

#[test]
fn a_run_writes_a_consistent_track() {
    let dir = tempfile::tempdir().unwrap();
    let (city, model, db) = setup(dir.path());
    let config = LocalizerConfig {
        filter: FilterConfig {
            particles: 2000,
            seed: 4,
            ..FilterConfig::default()
        },
        ..LocalizerConfig::default()
    };
    let prior = Initialization::Gaussian {
        centre: Enu::new(0.0, 0.0),
        sigma: 100.0,
    };
    let mut loc = Localizer::new(&model, &db, &config, prior).unwrap();
    let mut steps = Vec::new();
    for k in 0..5 {
        let p = Enu::new(-60.0 + 10.0 * k as f64, 0.0);
        let image = city.view(
            &Camera::street(p, std::f64::consts::FRAC_PI_2, 90.0, 32, 16),
            Condition::Sunny,
        );
        steps.push(
            loc.step(&FrameInput {
                image,
                time: k as f64,
                odometry: Odometry::Enu(Enu::new(10.0, 0.0)),
                heading: Some(std::f64::consts::FRAC_PI_2),
                truth: Some(p),
            })
            .unwrap(),
        );
    }
    assert_eq!(
        steps.iter().map(|s| s.index).collect::<Vec<_>>(),
        [0, 1, 2, 3, 4]
    );
    for s in &steps {
        let t = s.truth.unwrap();
        assert!((s.error.unwrap() - s.estimate.mean.distance(t)).abs() < 1e-9);
        assert!(
            s.particle_rmse.unwrap() >= s.error.unwrap() - 1e-9,
            "RMSE ≥ error of the mean"
        );
    }

    let csv = output::csv(&steps);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 6);
    let cols = lines[0].split(',').count();
    assert!(lines.iter().all(|l| l.split(',').count() == cols));

    let gj: serde_json::Value =
        serde_json::from_str(&output::geojson(&steps, db.grid().frame())).unwrap();
    let features = gj["features"].as_array().unwrap();
    assert_eq!(features.len(), 2);
    let est = features[0]["geometry"]["coordinates"].as_array().unwrap();
    assert_eq!(est.len(), 5);
    let first = db.grid().frame().to_latlon(steps[0].estimate.mean);
    assert!(
        (est[0][0].as_f64().unwrap() - first.lon).abs() < 1e-7,
        "GeoJSON is lon, lat"
    );
    assert!((est[0][1].as_f64().unwrap() - first.lat).abs() < 1e-7);

    // One step: a Point each (a LineString needs two positions, RFC 7946).
    let gj: serde_json::Value =
        serde_json::from_str(&output::geojson(&steps[..1], db.grid().frame())).unwrap();
    for f in gj["features"].as_array().unwrap() {
        assert_eq!(f["geometry"]["type"], "Point", "{f}");
        assert_eq!(f["geometry"]["coordinates"].as_array().unwrap().len(), 2);
    }
    let gj: serde_json::Value =
        serde_json::from_str(&output::geojson(&[], db.grid().frame())).unwrap();
    assert!(gj["features"].as_array().unwrap().is_empty());

    check_gpx(&steps, db.grid().frame());

    let s = output::summary(&steps).unwrap();
    assert_eq!(s.steps, 5);
    assert!((s.final_error - steps[4].error.unwrap()).abs() < 1e-12);

    // A database from another model is refused.
    let other = Model::new(model.config.clone(), &Device::flex(), 99).unwrap();
    assert!(Localizer::new(
        &other,
        &db,
        &config,
        Initialization::Gaussian {
            centre: Enu::new(0.0, 0.0),
            sigma: 10.0
        }
    )
    .is_err());
}

/// A model whose ground head is told the FOV needs the camera's: without
/// it the localizer refuses to start, rather than assume one.
#[test]
fn a_model_told_the_fov_needs_the_cameras() {
    let dir = tempfile::tempdir().unwrap();
    let told = NetConfig {
        fov_input: true,
        ..NetConfig::tiny()
    };
    let (_, model, db) = setup_model(dir.path(), 60.0, told);
    let prior = || Initialization::Gaussian {
        centre: Enu::new(0.0, 0.0),
        sigma: 10.0,
    };
    let mut config = LocalizerConfig::default();
    let Err(err) = Localizer::new(&model, &db, &config, prior()) else {
        panic!("started without the camera's FOV");
    };
    assert!(err.to_string().contains("camera_fov_deg"), "{err}");
    config.camera_fov_deg = Some(72.0);
    assert!(Localizer::new(&model, &db, &config, prior()).is_ok());
    config.camera_fov_deg = Some(200.0);
    assert!(Localizer::new(&model, &db, &config, prior()).is_err());
}

/// The GPX file read back by an independent strict reader (the `gpx`
/// crate refuses unknown elements and malformed times): GPX 1.1, the
/// estimate and the truth as tracks, each point at its lat/lon with its
/// frame's time after the start, the spread as an extension field.
fn check_gpx(steps: &[rewag_localize::StepRecord], frame: &rewag_geo::LocalFrame) {
    let start = chrono::DateTime::parse_from_rfc3339("2011-09-26T13:02:25.250Z")
        .unwrap()
        .to_utc();
    let text = output::gpx(steps, frame, start);
    check_gpx_order(&text);
    let g = gpx::read(text.as_bytes()).unwrap_or_else(|e| panic!("{e}\n{text}"));
    assert_eq!(g.version, gpx::GpxVersion::Gpx11);
    let names: Vec<_> = g.tracks.iter().map(|t| t.name.clone().unwrap()).collect();
    assert_eq!(names, ["rewag estimate", "truth"]);
    for (track, truth) in g.tracks.iter().zip([false, true]) {
        assert_eq!(track.segments.len(), 1);
        let points = &track.segments[0].points;
        assert_eq!(points.len(), steps.len());
        for (p, r) in points.iter().zip(steps) {
            let want = if truth {
                frame.to_latlon(r.truth.unwrap())
            } else {
                r.latlon
            };
            assert!((p.point().y() - want.lat).abs() < 1e-7);
            assert!((p.point().x() - want.lon).abs() < 1e-7);
            let at: String = p.time.unwrap().format().unwrap();
            let got = chrono::DateTime::parse_from_rfc3339(&at).unwrap();
            let ms = (got.to_utc() - start).num_milliseconds();
            assert_eq!(ms, (r.time * 1e3).round() as i64, "{at}");
        }
    }
    // One spread per estimate, as written.
    let spreads: Vec<f64> = text
        .split("<rewag:spread>")
        .skip(1)
        .map(|s| s.split('<').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(spreads.len(), steps.len());
    for (s, r) in spreads.iter().zip(steps) {
        assert!((s - r.estimate.spread).abs() < 1e-3);
    }
    // Without truth, no truth track.
    let mut blind = steps.to_vec();
    for r in &mut blind {
        r.truth = None;
    }
    let g = gpx::read(output::gpx(&blind, frame, start).as_bytes()).unwrap();
    assert_eq!(g.tracks.len(), 1);
}

/// The GPX 1.1 schema's content models for the elements rewag writes
/// (`xsd:sequence`: each child at most in this order), checked on every
/// element; extension children must be in another namespace.
fn check_gpx_order(text: &str) {
    use xml::reader::{EventReader, XmlEvent};
    const GPX: &str = "http://www.topografix.com/GPX/1/1";
    let order = |parent: &str| -> &'static [&'static str] {
        match parent {
            "gpx" => &["metadata", "wpt", "rte", "trk", "extensions"],
            "trk" => &[
                "name",
                "cmt",
                "desc",
                "src",
                "link",
                "number",
                "type",
                "extensions",
                "trkseg",
            ],
            "trkseg" => &["trkpt", "extensions"],
            "trkpt" => &[
                "ele",
                "time",
                "magvar",
                "geoidheight",
                "name",
                "cmt",
                "desc",
                "src",
                "link",
                "sym",
                "type",
                "fix",
                "sat",
                "hdop",
                "vdop",
                "pdop",
                "ageofdgpsdata",
                "dgpsid",
                "extensions",
            ],
            _ => &[],
        }
    };
    // (element, namespace, position of the last child in its sequence)
    let mut stack: Vec<(String, String, usize)> = Vec::new();
    for event in EventReader::new(text.as_bytes()) {
        match event.unwrap() {
            XmlEvent::StartElement {
                name, attributes, ..
            } => {
                let ns = name.namespace.clone().unwrap_or_default();
                match stack.last_mut() {
                    None => {
                        assert_eq!((name.local_name.as_str(), ns.as_str()), ("gpx", GPX));
                        let attr = |n: &str| attributes.iter().find(|a| a.name.local_name == n);
                        assert_eq!(attr("version").unwrap().value, "1.1");
                        assert!(attr("creator").is_some());
                    }
                    Some((parent, _, _)) if parent == "extensions" => {
                        assert_ne!(
                            ns, GPX,
                            "extension {} in the GPX namespace",
                            name.local_name
                        );
                    }
                    Some((parent, parent_ns, last)) if *parent_ns == GPX => {
                        assert_eq!(ns, GPX, "{} in another namespace", name.local_name);
                        let at = order(parent)
                            .iter()
                            .position(|c| *c == name.local_name)
                            .unwrap_or_else(|| panic!("<{}> in <{parent}>", name.local_name));
                        assert!(
                            at >= *last,
                            "<{}> out of order in <{parent}>",
                            name.local_name
                        );
                        *last = at;
                    }
                    Some(_) => {}
                }
                if name.local_name == "trkpt" {
                    let value = |n: &str| -> f64 {
                        let a = attributes.iter().find(|a| a.name.local_name == n).unwrap();
                        a.value.parse().unwrap()
                    };
                    assert!((-90.0..=90.0).contains(&value("lat")));
                    assert!((-180.0..180.0).contains(&value("lon")));
                }
                stack.push((name.local_name, ns, 0));
            }
            XmlEvent::EndElement { .. } => {
                stack.pop();
            }
            _ => {}
        }
    }
}

/// The city's tiles with the westmost column missing from the imagery.
struct WestBlank<'a>(CitySource<'a>);

impl rewag_data::sources::SatelliteSource for WestBlank<'_> {
    fn describe(&self) -> String {
        self.0.describe()
    }
    fn tile(
        &mut self,
        grid: &TileGrid,
        tile: rewag_geo::TileId,
        px: u32,
    ) -> Result<image::RgbImage, rewag_data::DataError> {
        if tile.col == 0 {
            return Ok(image::RgbImage::new(px, px));
        }
        self.0.tile(grid, tile, px)
    }
    fn coverage(&self, _grid: &TileGrid, tile: rewag_geo::TileId) -> Option<f64> {
        Some(if tile.col == 0 { 0.0 } else { 1.0 })
    }
}

/// A particle in a tile without imagery gets the likelihood of no
/// information (the mean of the others'), and its blank tile's score takes
/// no part in the frame's best score: the other particles are scored as if
/// it were not there (#22).
#[test]
fn particles_in_tiles_without_imagery_get_no_information() {
    let dir = tempfile::tempdir().unwrap();
    let (city, model, _) = setup(dir.path());
    let grid = TileGrid::new(
        SearchArea::in_frame(*city.frame(), Enu::new(-240.0, -180.0), 480.0, 360.0).unwrap(),
        60.0,
    )
    .unwrap();
    let options = BuildOptions {
        tile_px: 32,
        batch: 20,
    };
    let db = build(
        &dir.path().join("blank.safetensors"),
        &model,
        &mut WestBlank(CitySource { city: &city }),
        grid,
        options,
        |_| {},
    )
    .unwrap();
    let frame = one_frame(&city, &model);
    let scorer = rewag_net::shortcut::FrameScorer::new(model.pose_basis(&frame));
    let scores = |positions: &[Enu]| -> (Vec<f64>, Vec<f32>) {
        let particles = Particles::from_positions(positions, None);
        let mut buffers = Buffers::default();
        let mut m = TileMeasurement::new(
            &db,
            &scorer,
            Some(1.0),
            SimilarityModel::Gaussian { sigma: 0.1 },
            &mut buffers,
        );
        let mut out = vec![0.0; positions.len()];
        m.log_likelihoods(&particles, &mut out);
        (out, buffers.similarities)
    };
    let imaged = [
        Enu::new(0.0, 0.0),
        Enu::new(17.3, -44.1),
        Enu::new(200.0, -170.0),
    ];
    let blank = [Enu::new(-230.0, 0.0), Enu::new(-200.0, 150.0)];
    let outside = Enu::new(1000.0, 0.0);
    let all: Vec<Enu> = imaged
        .iter()
        .chain(&blank)
        .copied()
        .chain([outside])
        .collect();
    let (out, sims) = scores(&all);
    let (alone, _) = scores(&imaged);
    for i in 0..imaged.len() {
        assert_eq!(out[i], alone[i], "imaged particle {i}");
    }
    let flat = rewag_localize::no_information(alone.iter().copied());
    for i in imaged.len()..imaged.len() + blank.len() {
        assert!(sims[i].is_nan(), "blank particle {i}'s score is not used");
        assert_eq!(out[i], flat, "blank particle {i}");
    }
    // Outside the database stays the floor, below no information.
    assert!(out[all.len() - 1] < flat);
}
