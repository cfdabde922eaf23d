//! A `redis-server` child process on a fresh loopback port, for tests and
//! `trompe bench cluster`: no persistence, stopped when dropped.

use std::io::{BufRead, BufReader, Write};
use std::net::{TcpListener, TcpStream};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub struct RedisServer {
    pub port: u16,
    child: Child,
    /// Configuration beyond the defaults (`--requirepass`, `--user`), kept
    /// across restarts.
    config: Vec<String>,
}

#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error("could not start {bin}: {source} (install Debian's redis-server, or set TROMPE_REDIS_SERVER)")]
    Spawn { bin: PathBuf, source: std::io::Error },
    #[error("redis-server on port {0} did not answer within 5 s")]
    NoAnswer(u16),
}

fn binary() -> PathBuf {
    std::env::var_os("TROMPE_REDIS_SERVER").map_or_else(|| "redis-server".into(), PathBuf::from)
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("a free loopback port")
}

impl RedisServer {
    pub fn start() -> Result<Self, ServerError> {
        Self::on_port(free_port(), Vec::new())
    }

    /// A server with more configuration, as on its command line:
    /// `["--requirepass", "secret"]`, `["--user", "gateway on >pw ~trompe:* +get"]`.
    pub fn start_with(config: &[&str]) -> Result<Self, ServerError> {
        Self::on_port(free_port(), config.iter().map(|s| s.to_string()).collect())
    }

    fn on_port(port: u16, config: Vec<String>) -> Result<Self, ServerError> {
        let bin = binary();
        let child = Command::new(&bin)
            .args(["--port", &port.to_string(), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no"])
            .args(&config)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|source| ServerError::Spawn { bin, source })?;
        let server = RedisServer { port, child, config };
        let t0 = Instant::now();
        // Any reply to a PING will do: one that asks for a password is an answer too.
        while !answers(port) {
            if t0.elapsed() > Duration::from_secs(5) {
                return Err(ServerError::NoAnswer(port));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(server)
    }

    pub fn url(&self) -> String {
        format!("redis://127.0.0.1:{}", self.port)
    }

    /// Stops the server the hard way (every key is lost) and starts a new
    /// one on the same port after `down`.
    pub fn restart(&mut self, down: Duration) -> Result<(), ServerError> {
        self.stop();
        std::thread::sleep(down);
        let fresh = Self::on_port(self.port, std::mem::take(&mut self.config))?;
        *self = fresh;
        Ok(())
    }

    fn stop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Whether a Redis server on `port` replies to a PING.
fn answers(port: u16) -> bool {
    let reply = || -> std::io::Result<String> {
        let mut s = TcpStream::connect_timeout(&([127, 0, 0, 1], port).into(), Duration::from_millis(200))?;
        s.set_read_timeout(Some(Duration::from_millis(500)))?;
        s.write_all(b"PING\r\n")?;
        let mut line = String::new();
        BufReader::new(s).read_line(&mut line)?;
        Ok(line)
    };
    reply().is_ok_and(|l| l.starts_with('+') || l.starts_with('-'))
}

impl Drop for RedisServer {
    fn drop(&mut self) {
        self.stop();
    }
}
