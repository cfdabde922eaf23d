//! `trompe serve`: the campus to browsers, the web client and the
//! WebSocket on one port, rendered in-process or by a cluster's workers.

use anyhow::Result;
use clap::Args;
use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;
use trompe_director::Settings;
use trompe_gateway::auth::{Token, MIN_TOKEN_LEN};
use trompe_gateway::cli::{terminated, SceneArgs};
use trompe_gateway::codec::{self, Policy};
use trompe_gateway::limits::Limits;
use trompe_gateway::origin::AllowedOrigins;
use trompe_gateway::server::Edge;
use trompe_gateway::{cluster, server};
use trompe_queue::redis_queue;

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
    /// (redis://[user[:password]@]host:port, unix:///path) instead of
    /// in-process threads. The password may come in TROMPE_REDIS_PASSWORD
    /// instead, kept off the command line.
    #[arg(long)]
    redis: Option<String>,
    /// Access token (default: a random one, printed in the URL). Off
    /// loopback it must have at least 16 characters.
    #[arg(long, env = "TROMPE_TOKEN")]
    token: Option<String>,
    #[command(flatten)]
    edge: EdgeArgs,
    /// Impostor compression on the wire.
    #[arg(long, value_enum, default_value_t = WireCodec::Auto)]
    codec: WireCodec,
    /// The error budget of `--codec auto`: the RMS (0..255, over the
    /// premultiplied RGBA of each impostor) lossy WebP may add to it.
    #[arg(long, value_name = "RMS", default_value_t = codec::DEFAULT_MAX_RMS)]
    max_rms: f64,
    /// Re-render an impostor when its key-point error passes this many pixels.
    #[arg(long, default_value_t = 1.0)]
    threshold: f64,
    /// Draw every terrain tile as an impostor, without near-field ground
    /// patches (what `trompe bench` composites natively).
    #[arg(long)]
    no_near_field: bool,
    /// Strata per texel side (upgrade-strata^2 samples, 5 times that where
    /// they disagree) of the re-render an impostor gets once it is good
    /// enough and eq. 4 says it will be shown at least 2 s, while the
    /// server has little else to do; 0 (or no more than the scene's
    /// --strata) turns upgrades off.
    #[arg(long, default_value_t = 4)]
    upgrade_strata: u32,
    /// Before listening, render what a browser window of this size
    /// (WIDTHxHEIGHT, e.g. 1024x768) is first sent at the scene's start
    /// view: the first visitor then finds the ground patches made (they are
    /// the same for everyone) and the scene's lazily built structures
    /// ready. Off by default: the server listens at once.
    #[arg(long, value_name = "WIDTHxHEIGHT", value_parser = parse_size, conflicts_with = "redis")]
    warm: Option<(u32, u32)>,
    #[command(flatten)]
    scene: SceneArgs,
}

/// Who may connect, and what each connection may spend.
#[derive(Args)]
struct EdgeArgs {
    /// A page origin besides this server's own and loopback that may open
    /// the WebSocket, such as https://viewer.example.org (repeatable).
    #[arg(long, value_name = "ORIGIN")]
    allow_origin: Vec<String>,
    /// Connections open at once, WebSockets included.
    #[arg(long, default_value_t = Limits::default().max_connections)]
    max_connections: usize,
    /// Connections open at once from one address.
    #[arg(long, default_value_t = Limits::default().max_per_address)]
    max_connections_per_address: usize,
    /// Seconds a client has to send a request's headers.
    #[arg(long, value_name = "S", default_value_t = Limits::default().header_timeout.as_secs_f64())]
    header_timeout: f64,
    /// Seconds a WebSocket has to answer the challenge with its Hello.
    #[arg(long, value_name = "S", default_value_t = Limits::default().hello_timeout.as_secs_f64())]
    hello_timeout: f64,
    /// Seconds a session may send nothing, not even a pong, before it is
    /// closed; it is pinged every third of that.
    #[arg(long, value_name = "S", default_value_t = Limits::default().idle_timeout.as_secs_f64())]
    idle_timeout: f64,
    /// Failed logins one address may make in a burst, before it is held
    /// to --failed-logins-per-second.
    #[arg(long, default_value_t = Limits::default().failed_login_burst)]
    failed_login_burst: u32,
    /// Failed logins one address may make per second after its burst.
    #[arg(long, default_value_t = Limits::default().failed_logins_per_s)]
    failed_logins_per_second: f64,
    /// Viewpoints one session has decided per second at most; between
    /// decisions only the newest waits.
    #[arg(long, default_value_t = 1.0 / Limits::default().viewpoint_interval.as_secs_f64())]
    max_viewpoints_per_second: f64,
    /// Messages read from one session's socket per second at most (after
    /// a burst of 64); a client sending faster waits on its own socket.
    #[arg(long, default_value_t = Limits::default().max_messages_per_s)]
    max_messages_per_second: f64,
    /// Jobs one session has in the render queue at once; its other
    /// requests wait in the session, the best first, until some finish.
    #[arg(long, default_value_t = Limits::default().max_jobs_per_session)]
    max_jobs_per_session: usize,
    /// Bytes queued for one session's client at most (a client that reads
    /// slowly): past them, impostors superseded by a newer image are
    /// dropped, then the lowest-priority ones, to be asked for again.
    #[arg(long, value_name = "BYTES", default_value_t = Limits::default().max_output_per_session)]
    max_output_per_session: usize,
    /// Serve https:// and wss:// with this PEM certificate chain (leaf
    /// first); needs --tls-key.
    #[arg(long, value_name = "PEM", requires = "tls_key")]
    tls_cert: Option<std::path::PathBuf>,
    /// The PEM private key of --tls-cert.
    #[arg(long, value_name = "PEM", requires = "tls_cert")]
    tls_key: Option<std::path::PathBuf>,
}

impl EdgeArgs {
    fn edge(&self) -> Result<Edge> {
        let seconds = |flag: &str, s: f64| {
            anyhow::ensure!(s > 0.0 && s.is_finite(), "--{flag} must be a positive number of seconds, not {s}");
            Ok(Duration::from_secs_f64(s))
        };
        anyhow::ensure!(self.max_connections > 0 && self.max_connections_per_address > 0, "the connection caps must be at least 1");
        anyhow::ensure!(self.failed_login_burst > 0, "--failed-login-burst must be at least 1");
        anyhow::ensure!(self.max_jobs_per_session > 0, "--max-jobs-per-session must be at least 1");
        anyhow::ensure!(
            self.max_messages_per_second >= 1.0 && self.max_messages_per_second.is_finite(),
            "--max-messages-per-second must be a number of at least 1, not {}",
            self.max_messages_per_second
        );
        anyhow::ensure!(
            self.max_output_per_session >= 64 * 1024,
            "--max-output-per-session must be at least 65536 bytes (one impostor), not {}",
            self.max_output_per_session
        );
        anyhow::ensure!(
            self.failed_logins_per_second > 0.0 && self.failed_logins_per_second.is_finite(),
            "--failed-logins-per-second must be a positive number"
        );
        let idle_timeout = seconds("idle-timeout", self.idle_timeout)?;
        let limits = Limits {
            max_connections: self.max_connections,
            max_per_address: self.max_connections_per_address,
            header_timeout: seconds("header-timeout", self.header_timeout)?,
            hello_timeout: seconds("hello-timeout", self.hello_timeout)?,
            idle_timeout,
            ping_interval: idle_timeout / 3,
            failed_login_burst: self.failed_login_burst,
            failed_logins_per_s: self.failed_logins_per_second,
            viewpoint_interval: seconds("max-viewpoints-per-second (its inverse)", 1.0 / self.max_viewpoints_per_second)?,
            max_messages_per_s: self.max_messages_per_second,
            max_jobs_per_session: self.max_jobs_per_session,
            max_output_per_session: self.max_output_per_session,
        };
        let tls = match (&self.tls_cert, &self.tls_key) {
            (Some(cert), Some(key)) => Some(trompe_gateway::tls::server_config(cert, key)?),
            _ => None,
        };
        Ok(Edge { origins: AllowedOrigins::new(&self.allow_origin).map_err(anyhow::Error::msg)?, limits, tls })
    }
}

/// Whether `host` (a --host value) is reachable from this machine only.
fn is_loopback(host: &str) -> bool {
    let bare = host.trim_start_matches('[').trim_end_matches(']');
    bare.eq_ignore_ascii_case("localhost") || bare.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// The token to serve `host` with: refused when other machines can reach
/// the host and the token is weak.
fn token_for(host: &str, given: Option<String>) -> Result<Token> {
    let token = given.map(Token::new).unwrap_or_else(Token::random);
    match token.weakness() {
        Some(why) if !is_loopback(host) => anyhow::bail!(
            "--token (or TROMPE_TOKEN) is too weak to serve --host {host}, which other machines can reach: {why}. \
             Give at least {MIN_TOKEN_LEN} random characters (e.g. `openssl rand -hex 16`), or leave it out for a random one."
        ),
        _ => Ok(token),
    }
}

/// WIDTHxHEIGHT, both positive.
fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("expected WIDTHxHEIGHT such as 1024x768, not {s:?}");
    let (w, h) = s.split_once('x').ok_or_else(bad)?;
    let (w, h) = (w.trim().parse::<u32>().map_err(|_| bad())?, h.trim().parse::<u32>().map_err(|_| bad())?);
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(format!("{s}: width and height must be 1 to 16384 pixels"));
    }
    Ok((w, h))
}

/// Renders what a `width` x `height` client settled at the scene's start
/// view has (`--warm`), through `renderer`, and says how long it took.
fn warm(renderer: &trompe_render::Renderer, settings: &Settings, (width, height): (u32, u32)) -> Result<()> {
    let t0 = std::time::Instant::now();
    let scene = renderer.scene();
    // The camera as a session gets it: the start view sent to the page
    // and back as its first viewpoint.
    let start = trompe_core::camera::Camera::from_pose(&scene.start, 60.0, width, height)?;
    let cam = trompe_core::camera::Camera::from_viewpoint(&start.to_viewpoint(0))?;
    let targets = trompe_director::settled(scene, &trompe_director::View::still(cam), settings);
    for (k, (id, target)) in targets.iter().enumerate() {
        if let Err(e) = renderer.render_target(*id, target) {
            anyhow::bail!("warming the start view: render {k} of {} (object {id}) failed: {e}", targets.len());
        }
    }
    tracing::info!("warmed the start view at {width}x{height}: {} renders in {:.1} s", targets.len(), t0.elapsed().as_secs_f64());
    Ok(())
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum WireCodec {
    /// Per impostor the smaller of zlib and the smallest lossy WebP whose
    /// added RMS is within `--max-rms`.
    Auto,
    /// zlib of premultiplied RGBA (lossless).
    Zlib,
    /// Uncompressed premultiplied RGBA.
    Raw,
}

pub fn serve(a: ServeArgs) -> Result<()> {
    anyhow::ensure!(a.threshold > 0.0 && a.threshold.is_finite(), "--threshold must be a positive number of pixels, not {}", a.threshold);
    let token = token_for(&a.host, a.token)?;
    let edge = a.edge.edge()?;
    anyhow::ensure!(
        a.upgrade_strata <= trompe_render::MAX_JOB_STRATA,
        "--upgrade-strata must be 0 to {}, not {}",
        trompe_render::MAX_JOB_STRATA,
        a.upgrade_strata
    );
    let settings = Settings {
        threshold_px: a.threshold,
        near_field: !a.no_near_field,
        base_strata: a.scene.spec()?.strata,
        upgrade_strata: Some(a.upgrade_strata).filter(|&s| s > 0),
        ..Settings::default()
    };
    anyhow::ensure!(
        a.max_rms >= 0.0 && a.max_rms.is_finite(),
        "--max-rms must be a non-negative RMS on the 0..255 scale, not {}",
        a.max_rms
    );
    let codec = match a.codec {
        WireCodec::Auto => Policy::Budgeted { max_rms: a.max_rms },
        WireCodec::Zlib => Policy::Zlib,
        WireCodec::Raw => Policy::Raw,
    };
    // What must live as long as the server: the render threads, or the Redis result reader.
    let (shared, _keep, rendered_by): (_, Box<dyn std::any::Any>, String) = match &a.redis {
        None => {
            let renderer = a.scene.spec()?.load()?;
            if let Some(size) = a.warm {
                warm(&renderer, &settings, size)?;
            }
            let workers = a.workers.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
            let (shared, pool) = server::embedded(renderer, workers, token.clone(), settings, codec);
            (shared, Box::new(pool), format!("with {workers} render workers"))
        }
        Some(url) => {
            let spec = a.scene.spec()?;
            let scene = Arc::new(spec.scene()?);
            let (shared, _queue, reader) = cluster::gateway(scene, url, &spec, token.clone(), settings, codec)?;
            (shared, Box::new(reader), format!("through Redis at {} (scene key {})", redis_queue::redacted(url), spec.namespace()))
        }
    };
    let scene = shared.scene.clone();
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        let listener = server::bind(&a.host, a.port).await?;
        let addr = listener.local_addr()?;
        let mut out = std::io::stdout().lock();
        writeln!(out, "Trompe is serving \"{}\" {rendered_by}.", scene.name)?;
        let scheme = if edge.tls.is_some() { "https" } else { "http" };
        writeln!(out, "Open {scheme}://{addr}/?token={}", token.as_str())?;
        out.flush()?;
        drop(out);
        tokio::select! {
            served = server::serve(listener, a.web_dir, shared, edge) => served?,
            _ = terminated() => tracing::info!("stopping on a signal"),
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::{is_loopback, parse_size, token_for};

    #[test]
    fn weak_tokens_are_refused_off_loopback_only() {
        for host in ["127.0.0.1", "localhost", "::1", "[::1]", "127.0.0.2"] {
            assert!(is_loopback(host), "{host}");
            assert!(token_for(host, Some("sesame".into())).is_ok(), "{host}");
        }
        for host in ["0.0.0.0", "::", "192.168.1.4", "campus.example"] {
            assert!(!is_loopback(host), "{host}");
            for weak in ["change-me", "sesame", "0123456789abcde"] {
                let e = token_for(host, Some(weak.into())).unwrap_err().to_string();
                assert!(e.contains("--token") && e.contains(host), "{e}");
            }
            assert!(token_for(host, Some("0123456789abcdef".into())).is_ok());
            assert!(token_for(host, None).is_ok(), "a random token is strong");
        }
    }

    #[test]
    fn a_warm_size_is_width_by_height() {
        assert_eq!(parse_size("1024x768"), Ok((1024, 768)));
        for bad in ["1024", "x768", "1024x", "0x768", "1024x-1", "99999x10", "axb"] {
            let e = parse_size(bad).unwrap_err();
            assert!(e.contains(bad) || e.contains("WIDTHxHEIGHT"), "{bad}: {e}");
        }
    }
}
