//! The gateway: the process a browser talks to. It serves the built web
//! client and a WebSocket on one port, admits clients that prove they hold
//! the token, runs one director [`trompe_director::session::Session`] per connection, submits
//! its render jobs to the cluster's queue, and compresses finished
//! impostors on their way out.
//!
//! The socket loop in [`server`] only moves bytes; admission ([`auth`]),
//! page origins ([`origin`]), connection [`limits`], each session's bounded
//! [`outbox`], sessions and compression ([`codec`]) are plain types tested alone; [`tls`] reads a
//! certificate for `https://` and `wss://`.
//! [`cluster`] puts the gateway and separate worker processes on one Redis,
//! which load the scene the gateway's [`spec::SceneSpec`] names. [`load`]
//! drives a gateway over loopback with many clients (`trompe bench load`).

pub mod auth;
pub mod cli;
pub mod cluster;
pub mod codec;
pub mod hub;
pub mod limits;
pub mod load;
pub mod origin;
pub mod outbox;
pub mod server;
pub mod spec;
pub mod tls;
