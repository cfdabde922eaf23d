//! The load test ([`trompe_gateway::load`]) in small, against the real
//! server: eight walking clients alone, then beside a slow reader and a
//! flood client, then alone again, on one server in one run. The
//! well-behaved clients meet no errors, their median latency from a
//! viewpoint to its first impostor stays within twice the unloaded one,
//! the flood is decided no faster than the per-session viewpoint limit,
//! and resident memory grows by less than a stated bound.

mod common;

use common::*;
use std::net::SocketAddr;
use std::time::Duration;
use trompe_gateway::auth::Token;
use trompe_gateway::limits::Limits;
use trompe_gateway::load::{self, Load, Report};

/// What the process may grow by under load: the slow reader's outbox
/// (8 MiB), the flood's queue, the render caches (tens of MiB) and the
/// allocator's slack, with room to spare.
const RSS_GROWTH_MIB: f64 = 256.0;

/// One run; on a machine too busy to answer four viewpoints in it, the
/// same again for twice as long (up to 40 s). Well-behaved clients never
/// meet an error.
async fn phase(addr: SocketAddr, load: &Load) -> Report {
    let mut load = load.clone();
    loop {
        let r = load::run(addr, &Token::new(TOKEN), &load, "self").await.unwrap();
        eprintln!("{}", r.table());
        assert!(r.errors.is_empty(), "well-behaved clients met errors: {:?}", r.errors);
        if r.latencies >= 4 || load.duration >= Duration::from_secs(40) {
            assert!(r.latencies >= 4, "only {} viewpoints were answered in {:?}: nothing to compare", r.latencies, load.duration);
            return r;
        }
        load.duration *= 2;
    }
}

/// Walkers alone, beside the flood and the slow reader, alone again, each
/// run on lanes of its own (no run is handed images another made): the
/// loaded median latency against the slower unloaded one (the machine may
/// be busy with other work in either, and the ground patches, the same for
/// everyone, are made in the first), at least 25 ms so that jitter on a
/// few milliseconds is not a doubling. Ok, or what was measured.
async fn side_by_side(addr: SocketAddr, attempt: u32) -> Result<Report, String> {
    let shift = 30.0 * attempt as f64;
    let alone =
        Load { clients: 8, duration: Duration::from_secs(5), slow_reader: false, flood: false, lane_shift_m: shift, ..Load::default() };
    let before = phase(addr, &alone).await;
    let loaded = phase(addr, &Load { slow_reader: true, flood: true, lane_shift_m: shift + 7.0, ..alone.clone() }).await;
    let after = phase(addr, &Load { lane_shift_m: shift + 13.0, ..alone.clone() }).await;
    let unloaded = before.p50_ms.max(after.p50_ms).max(25.0);
    if loaded.p50_ms <= 2.0 * unloaded {
        Ok(loaded)
    } else {
        Err(format!(
            "beside a flood and a slow reader the walkers' median latency was {:.0} ms, over twice the unloaded {:.0} ms (runs of {:.0} and {:.0} ms)",
            loaded.p50_ms, unloaded, before.p50_ms, after.p50_ms
        ))
    }
}

/// The latency comparison is made side by side up to three times: a
/// machine shared with other work may be busy during one loaded run only,
/// but a server that lets a flood slow everyone fails every time.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_flood_is_throttled_while_walkers_keep_their_latency() {
    let r = start().await;
    let addr = SocketAddr::from(([127, 0, 0, 1], r.port));
    let mut failures = Vec::new();
    let loaded = loop {
        match side_by_side(addr, failures.len() as u32).await {
            Ok(loaded) => break loaded,
            Err(e) if failures.len() < 2 => failures.push(e),
            Err(e) => panic!("{e}; before it: {failures:?}"),
        }
    };
    let flood = loaded.flood.as_ref().expect("a flood client ran");
    assert!(flood.error.is_none(), "the flood client: {:?}", flood.error);
    let limit = 1.0 / Limits::default().viewpoint_interval.as_secs_f64();
    assert!(
        flood.decided_per_s <= 1.2 * limit + 1.0,
        "the flood had {:.0} viewpoints a second decided, past the limit of {limit}",
        flood.decided_per_s
    );
    assert!(
        flood.sent as f64 >= 5.0 * flood.decided as f64,
        "the flood sent {} viewpoints and {} were decided: it did not flood",
        flood.sent,
        flood.decided
    );
    let slow = loaded.slow.as_ref().expect("a slow reader ran");
    assert!(slow.read >= 2, "the slow reader read {} messages", slow.read);
    let growth = loaded.rss_growth_mib();
    assert!(growth < RSS_GROWTH_MIB, "resident memory grew by {growth:.0} MiB under load, past {RSS_GROWTH_MIB} MiB: {:?}", loaded.rss_mib);
}
