//! `trompe serve`: the campus to browsers, the web client and the
//! WebSocket on one port, rendered in-process or by a cluster's workers.

use anyhow::Result;
use clap::Args;
use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use trompe_director::Settings;
use trompe_gateway::auth::Token;
use trompe_gateway::cli::{terminated, SceneArgs};
use trompe_gateway::{cluster, server};
use trompe_proto::v1::Codec;

#[derive(Args)]
pub struct ServeArgs {
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// Port to listen on; 0 picks a free one.
    #[arg(long, default_value_t = 8080)]
    port: u16,
    /// The built web client (npm run build:web).
    #[arg(long, default_value = "web/dist")]
    web_dir: PathBuf,
    /// Render worker threads (default: one per core).
    #[arg(long, conflicts_with = "redis")]
    workers: Option<usize>,
    /// Leave rendering to `trompe worker` processes sharing this Redis
    /// (redis://host:port, unix:///path) instead of in-process threads.
    #[arg(long)]
    redis: Option<String>,
    /// Access token (default: a random one, printed in the URL).
    #[arg(long, env = "TROMPE_TOKEN")]
    token: Option<String>,
    /// Impostor compression on the wire.
    #[arg(long, value_enum, default_value_t = WireCodec::Zlib)]
    codec: WireCodec,
    /// Re-render an impostor when its key-point error passes this many pixels.
    #[arg(long, default_value_t = 1.0)]
    threshold: f64,
    /// Draw every terrain tile as an impostor, without near-field ground
    /// patches (what `trompe bench` composites natively).
    #[arg(long)]
    no_near_field: bool,
    #[command(flatten)]
    scene: SceneArgs,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum WireCodec {
    /// zlib of premultiplied RGBA (lossless).
    Zlib,
    /// Uncompressed premultiplied RGBA.
    Raw,
}

pub fn serve(a: ServeArgs) -> Result<()> {
    anyhow::ensure!(a.threshold > 0.0 && a.threshold.is_finite(), "--threshold must be a positive number of pixels, not {}", a.threshold);
    let token = a.token.map(Token::new).unwrap_or_else(Token::random);
    let settings = Settings { threshold_px: a.threshold, near_field: !a.no_near_field, ..Settings::default() };
    let codec = match a.codec {
        WireCodec::Zlib => Codec::ZlibRgba,
        WireCodec::Raw => Codec::RawRgba,
    };
    // What must live as long as the server: the render threads, or the Redis result reader.
    let (shared, _keep, rendered_by): (_, Box<dyn std::any::Any>, String) = match &a.redis {
        None => {
            let renderer = a.scene.spec()?.load()?;
            let workers = a.workers.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
            let (shared, pool) = server::embedded(renderer, workers, token.clone(), settings, codec);
            (shared, Box::new(pool), format!("with {workers} render workers"))
        }
        Some(url) => {
            let spec = a.scene.spec()?;
            let scene = Arc::new(spec.scene()?);
            let (shared, _queue, reader) = cluster::gateway(scene, url, &spec, token.clone(), settings, codec)?;
            (shared, Box::new(reader), format!("through Redis at {url} (scene key {})", spec.namespace()))
        }
    };
    let scene = shared.scene.clone();
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        let listener = server::bind(&a.host, a.port).await?;
        let addr = listener.local_addr()?;
        let mut out = std::io::stdout().lock();
        writeln!(out, "Trompe is serving \"{}\" {rendered_by}.", scene.name)?;
        writeln!(out, "Open http://{addr}/?token={}", token.as_str())?;
        out.flush()?;
        drop(out);
        tokio::select! {
            served = server::serve(listener, a.web_dir, shared) => served?,
            _ = terminated() => tracing::info!("stopping on a signal"),
        }
        Ok(())
    })
}
