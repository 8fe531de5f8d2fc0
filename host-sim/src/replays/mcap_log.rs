//! MCAP logs of replays: JSON messages with a JSON Schema per channel (the
//! encoding Foxglove plots). Channels: `/joints/true`, `/joints/nominal`,
//! `/joints/estimate`, `/valves`, `/pressures`, `/dp` (true and filtered ΔP),
//! `/tip`, `/events`, and the 3D scene in Foxglove's schemas, `/tf` and
//! `/scene` (`crate::replays::scene`). Chunks are LZ4-compressed (Foxglove reads
//! them): with the scene, a log takes about 105 kB per second. Written to a temporary file and renamed, so no half-written log
//! is left under the final name.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

use mcap::records::MessageHeader;
use mcap::{WriteOptions, Writer};
use serde_json::json;

use crate::error::SimError;
use crate::replays::replay::ReplayLog;
use crate::replays::scene;

/// Topics written, in order.
pub const TOPICS: [&str; 10] = [
    "/joints/true",
    "/joints/nominal",
    "/joints/estimate",
    "/valves",
    "/pressures",
    "/tip",
    "/events",
    "/tf",
    "/scene",
    "/dp",
];

/// The JSON Schema of a message with a time `t` and, per `(field,
/// description)`, an array of `len` numbers.
fn array_schema(title: &str, len: usize, fields: &[(&str, &str)]) -> serde_json::Value {
    let mut properties = serde_json::Map::new();
    properties.insert(
        "t".into(),
        json!({"type": "number", "description": "time [s]"}),
    );
    let mut required = vec![json!("t")];
    for (field, description) in fields {
        properties.insert(
            (*field).into(),
            json!({"type": "array", "items": {"type": "number"}, "minItems": len, "maxItems": len, "description": description}),
        );
        required.push(json!(field));
    }
    json!({
        "title": title,
        "type": "object",
        "properties": properties,
        "required": required
    })
}

/// The error of writing the MCAP log at `path`, for `map_err`: an I/O
/// failure as the operating system's reason ("No space left on device"),
/// not the MCAP crate's generic "I/O error from writing".
fn mcap_error<'a>(
    path: &'a Path,
    action: &'static str,
) -> impl Fn(mcap::McapError) -> SimError + 'a {
    move |source| match source {
        mcap::McapError::Io(source) => SimError::File {
            path: path.display().to_string(),
            action,
            source,
        },
        source => SimError::Mcap {
            path: path.display().to_string(),
            action,
            source,
        },
    }
}

/// Writes `log` as MCAP to `path`.
pub fn write_mcap(log: &ReplayLog, path: &Path) -> Result<(), SimError> {
    // a unique temporary file beside the log, deleted if anything below
    // fails: two replays into one folder never share it
    let tmp = crane_motions::output::temp_beside(path)?;
    let file = tmp
        .as_file()
        .try_clone()
        .map_err(crate::error::file_error(path, "cannot create the log"))?;
    let mut w: Writer<BufWriter<std::fs::File>> = WriteOptions::new()
        .compression(Some(mcap::Compression::Lz4))
        .profile("")
        .create(BufWriter::new(file))
        .map_err(mcap_error(path, "cannot write MCAP"))?;
    let mut channels = Vec::new();
    for (topic, (name, schema)) in TOPICS.iter().zip(&topic_schemas()) {
        let sid = w
            .add_schema(name, "jsonschema", schema.as_bytes())
            .map_err(mcap_error(path, "cannot write MCAP"))?;
        channels.push(
            w.add_channel(sid, topic, "json", &BTreeMap::new())
                .map_err(mcap_error(path, "cannot write MCAP"))?,
        );
    }
    let mut out = LogWriter {
        w,
        channels,
        seq: 0,
        path,
    };
    write_ticks(&mut out, log)?;
    write_scene(&mut out, log)?;
    write_events(&mut out, log)?;
    out.w
        .finish()
        .map_err(mcap_error(path, "cannot write MCAP"))?;
    drop(out);
    Ok(crane_motions::output::persist(tmp, path)?)
}

/// (schema name, schema text) per topic of [`TOPICS`]: ours named after
/// the topic, Foxglove's by their published names, which its 3D panel
/// looks for.
fn topic_schemas() -> Vec<(String, String)> {
    let joints = [("q", "q1..q3 [rad], q4 [m]")];
    let schemas = [
        array_schema("joints", 4, &joints),
        array_schema("joints", 4, &joints),
        array_schema("joints", 4, &joints),
        array_schema(
            "valves",
            4,
            &[
                ("command", "normalized spool command -1..1"),
                (
                    "trim",
                    "the pressure-feedback trim's share of the command (0 open loop)",
                ),
            ],
        ),
        array_schema(
            "pressures",
            8,
            &[("pa", "chamber pressures A0,B0,A1,B1,.. [Pa]")],
        ),
        array_schema("tip", 3, &[("position", "boom tip x,y,z [m]")]),
        json!({"title": "event", "type": "object",
               "properties": {"t": {"type": "number"}, "message": {"type": "string"}},
               "required": ["t", "message"]}),
    ];
    let dp_schema = array_schema(
        "dp",
        4,
        &[
            ("dp", "true ΔP = p_A − p_B per actuator [Pa]"),
            ("filtered", "the controller's filtered ΔP per actuator [Pa]"),
        ],
    );
    let mut named: Vec<(String, String)> = TOPICS
        .iter()
        .zip(&schemas)
        .map(|(topic, schema)| {
            (
                topic.trim_start_matches('/').to_string(),
                schema.to_string(),
            )
        })
        .collect();
    named.push((
        "foxglove.FrameTransforms".into(),
        scene::FRAME_TRANSFORMS_SCHEMA.into(),
    ));
    named.push((
        "foxglove.SceneUpdate".into(),
        scene::SCENE_UPDATE_SCHEMA.into(),
    ));
    named.push(("dp".into(), dp_schema.to_string()));
    named
}

/// The log being written: its channels (in [`TOPICS`] order) and the
/// messages' sequence.
struct LogWriter<'p> {
    w: Writer<BufWriter<std::fs::File>>,
    channels: Vec<u16>,
    seq: u32,
    path: &'p Path,
}

impl LogWriter<'_> {
    /// One JSON message on channel `ch` at time `t` [s].
    fn put(&mut self, ch: u16, t: f64, msg: serde_json::Value) -> Result<(), SimError> {
        self.seq += 1;
        let ns = (t * 1e9).round() as u64;
        self.w
            .write_to_known_channel(
                &MessageHeader {
                    channel_id: ch,
                    sequence: self.seq,
                    log_time: ns,
                    publish_time: ns,
                },
                msg.to_string().as_bytes(),
            )
            .map_err(mcap_error(self.path, "cannot write MCAP"))
    }
}

/// Each tick's joints, nominal and estimated joints, valves, pressures,
/// tip and ΔP.
fn write_ticks(out: &mut LogWriter<'_>, log: &ReplayLog) -> Result<(), SimError> {
    for tick in &log.ticks {
        let t = tick.t;
        out.put(out.channels[0], t, json!({"t": t, "q": tick.q}))?;
        if let Some(q) = tick.q_nominal {
            out.put(out.channels[1], t, json!({"t": t, "q": q}))?;
        }
        if let Some(q) = tick.estimate {
            out.put(out.channels[2], t, json!({"t": t, "q": q}))?;
        }
        out.put(
            out.channels[3],
            t,
            json!({"t": t, "command": tick.valves, "trim": tick.trim}),
        )?;
        out.put(out.channels[4], t, json!({"t": t, "pa": tick.pressures}))?;
        out.put(out.channels[5], t, json!({"t": t, "position": tick.tip}))?;
        let dp: [f64; 4] =
            std::array::from_fn(|j| tick.pressures[2 * j] - tick.pressures[2 * j + 1]);
        out.put(
            out.channels[9],
            t,
            json!({"t": t, "dp": dp, "filtered": tick.filtered_dp}),
        )?;
    }
    Ok(())
}

/// The 3D scene: the static parts once, the transforms every tick, the
/// cylinders every tick, the tip trail every `scene::TRAIL_PERIOD_S`.
fn write_scene(out: &mut LogWriter<'_>, log: &ReplayLog) -> Result<(), SimError> {
    // the 3D scene: the static parts once, the transforms every tick, the
    // tip trail every TRAIL_PERIOD_S; the nominal crane waits at the plan's
    // start before the table plays and stays at its end after, so that its
    // ghost's frames exist from the first tick
    let planned: Vec<[f64; 3]> = log.ticks.iter().filter_map(|t| t.tip_nominal).collect();
    if let Some(first) = log.ticks.first() {
        let msg = scene::static_scene(first.t, &log.crane, &planned);
        out.put(out.channels[8], first.t, msg)?;
    }
    let mut trail: Vec<[f64; 3]> = Vec::new();
    let mut pieces = 0;
    let mut next_trail = log.ticks.first().map_or(0.0, |t| t.t) + scene::TRAIL_PERIOD_S;
    let mut ghost = log.ticks.iter().find_map(|t| t.q_nominal);
    for tick in &log.ticks {
        let t = tick.t;
        ghost = tick.q_nominal.or(ghost);
        let mut transforms = scene::crane_transforms(t, &log.crane, "true", &tick.q);
        if let Some(q) = ghost {
            transforms.extend(scene::crane_transforms(t, &log.crane, "nominal", &q));
        }
        out.put(out.channels[7], t, scene::frame_transforms(transforms))?;
        let cranes = [("true", Some(tick.q)), ("nominal", ghost)];
        for ((prefix, q), rgba) in cranes.into_iter().zip(scene::CYLINDER_COLORS) {
            if let Some(q) = q {
                let msg =
                    scene::hydraulic_cylinders(t, &log.crane, prefix, &q, &log.cylinders, rgba);
                out.put(out.channels[8], t, msg)?;
            }
        }
        trail.push(tick.tip);
        let last = std::ptr::eq(tick, log.ticks.last().unwrap_or(tick));
        if t >= next_trail || last {
            out.put(out.channels[8], t, scene::tip_trail(t, pieces, &trail))?;
            pieces += 1;
            trail = vec![tick.tip];
            next_trail = t + scene::TRAIL_PERIOD_S;
        }
    }
    Ok(())
}

/// The replay's events.
fn write_events(out: &mut LogWriter<'_>, log: &ReplayLog) -> Result<(), SimError> {
    for e in &log.events {
        out.put(
            out.channels[6],
            e.t,
            json!({"t": e.t, "message": e.message}),
        )?;
    }
    Ok(())
}

/// Reads an MCAP file back: messages per topic (for tests and checks).
pub fn count_messages(path: &Path) -> Result<BTreeMap<String, usize>, SimError> {
    let bytes = crane_motions::input::read_capped(path, crane_motions::input::BINARY_CAP_BYTES)
        .map_err(crate::error::file_error(path, "cannot read"))?;
    let mut counts = BTreeMap::new();
    let stream =
        mcap::MessageStream::new(&bytes).map_err(mcap_error(path, "not a readable MCAP file"))?;
    for m in stream {
        let m = m.map_err(mcap_error(path, "corrupt MCAP message"))?;
        serde_json::from_slice::<serde_json::Value>(&m.data).map_err(|source| {
            SimError::LogMessage {
                path: path.display().to_string(),
                topic: m.channel.topic.clone(),
                source,
            }
        })?;
        *counts.entry(m.channel.topic.clone()).or_insert(0) += 1;
    }
    Ok(counts)
}

#[cfg(test)]
mod error_tests {
    /// A full disk says so, naming the log.
    #[test]
    fn a_full_disk_is_named() {
        let path = std::path::Path::new("out/circle.mcap");
        let enospc = std::io::Error::from_raw_os_error(28);
        let e = super::mcap_error(path, "cannot write MCAP")(mcap::McapError::Io(enospc));
        let text = e.to_string();
        assert!(
            text.starts_with("out/circle.mcap: cannot write MCAP: No space left on device"),
            "{text}"
        );
    }
}
