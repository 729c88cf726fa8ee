//! Optional TLS on the one port (`[server.tls]`), so robots and operators can reach the
//! service across networks they do not trust without a proxy in front of it.
//!
//! rustls with the ring provider. ALPN offers `h2` and `http/1.1`, so gRPC (which needs
//! HTTP/2) and REST/SSE share the port exactly as they do over plain TCP. Client
//! certificates (mTLS) are asked for only when `client_auth` says so. [`TlsListener`] does
//! the handshakes in tasks of their own and hands finished connections to `axum::serve`,
//! so the connections are served, and drained on shutdown, by the same code as the
//! plain-TCP path. No certificate configured: TLS is off and nothing here runs.

use rustls::RootCertStore;
use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer};
use rustls::server::WebPkiClientVerifier;
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::mpsc;
use tokio::task::JoinSet;
use tokio_rustls::TlsAcceptor;
use tokio_rustls::server::TlsStream;

/// Whether clients must show a certificate signed by `server.tls.client_ca_file`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClientAuth {
    /// No client certificate is asked for.
    #[default]
    None,
    /// A client certificate is asked for: a client without one is served, one whose
    /// certificate does not verify against `client_ca_file` is refused in the handshake.
    Optional,
    /// A handshake without a client certificate that verifies against `client_ca_file`
    /// is refused.
    Required,
}

impl ClientAuth {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Optional => "optional",
            Self::Required => "required",
        }
    }
}

/// `[server.tls]`: TLS is on when `cert_file` is set; all paths are PEM files.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TlsConfig {
    /// The server's certificate chain, leaf first.
    pub cert_file: Option<PathBuf>,
    /// The private key of the leaf certificate (PKCS#8, PKCS#1 or SEC1).
    pub key_file: Option<PathBuf>,
    /// The CA certificates that client certificates are verified against.
    pub client_ca_file: Option<PathBuf>,
    pub client_auth: ClientAuth,
    /// A connection whose handshake has not finished after this long is closed.
    pub handshake_timeout_s: f64,
}

impl Default for TlsConfig {
    fn default() -> Self {
        Self {
            cert_file: None,
            key_file: None,
            client_ca_file: None,
            client_auth: ClientAuth::None,
            handshake_timeout_s: 10.0,
        }
    }
}

/// Why the TLS configuration could not be turned into a rustls server configuration.
#[derive(Debug, thiserror::Error)]
pub enum TlsError {
    #[error("server.tls.{key} {}: {source}", path.display())]
    Pem {
        key: &'static str,
        path: PathBuf,
        source: rustls::pki_types::pem::Error,
    },
    #[error("server.tls.{key} {} holds no PEM certificate", path.display())]
    NoCertificate { key: &'static str, path: PathBuf },
    #[error("server.tls.client_ca_file {}: {source}", path.display())]
    ClientCa {
        path: PathBuf,
        source: rustls::Error,
    },
    #[error("server.tls.client_ca_file: {0}")]
    Verifier(#[from] rustls::server::VerifierBuilderError),
    #[error("server.tls.cert_file and key_file: {0}")]
    Rustls(#[from] rustls::Error),
    #[error("server.tls: {0}")]
    Incomplete(&'static str),
}

impl TlsConfig {
    /// TLS is on: `cert_file` is set.
    pub fn enabled(&self) -> bool {
        self.cert_file.is_some()
    }

    /// Every problem found, one per entry, for `Config::validate`: keys that need each
    /// other, then (only if those are consistent and TLS is on) whatever loading the files
    /// into a rustls configuration reports: a missing or unreadable file, a file without a
    /// certificate or key, a key that does not match the certificate.
    pub fn problems(&self) -> Vec<String> {
        let mut bad = Vec::new();
        match (&self.cert_file, &self.key_file) {
            (Some(_), None) => {
                bad.push("server.tls.cert_file is set but server.tls.key_file is not".to_string())
            }
            (None, Some(_)) => {
                bad.push("server.tls.key_file is set but server.tls.cert_file is not".to_string())
            }
            _ => {}
        }
        if !self.enabled()
            && (self.client_ca_file.is_some() || self.client_auth != ClientAuth::None)
        {
            bad.push(
                "server.tls.client_ca_file and server.tls.client_auth need server.tls.cert_file \
                 and server.tls.key_file (TLS is off)"
                    .to_string(),
            );
        }
        match (self.client_auth, &self.client_ca_file) {
            (ClientAuth::Optional | ClientAuth::Required, None) => bad.push(format!(
                "server.tls.client_auth is {} but server.tls.client_ca_file is not set",
                self.client_auth.as_str()
            )),
            (ClientAuth::None, Some(_)) => bad.push(
                "server.tls.client_ca_file is set but server.tls.client_auth is none \
                 (set it to optional or required)"
                    .to_string(),
            ),
            _ => {}
        }
        let t = self.handshake_timeout_s;
        if !(t.is_finite() && t > 0.0) {
            bad.push(format!(
                "server.tls.handshake_timeout_s must be a positive number, got {t}"
            ));
        }
        if bad.is_empty()
            && let Err(e) = self.server_config()
        {
            bad.push(e.to_string());
        }
        bad
    }

    /// The rustls server configuration read from the files (ring provider, TLS 1.2 and
    /// 1.3, ALPN `h2` then `http/1.1`, client certificates per `client_auth`); `None`
    /// when TLS is off.
    pub fn server_config(&self) -> Result<Option<Arc<rustls::ServerConfig>>, TlsError> {
        let Some(cert_file) = &self.cert_file else {
            return Ok(None);
        };
        let key_file = self
            .key_file
            .as_ref()
            .ok_or(TlsError::Incomplete("cert_file is set but key_file is not"))?;
        let chain = certificates("cert_file", cert_file)?;
        let key = PrivateKeyDer::from_pem_file(key_file).map_err(|source| TlsError::Pem {
            key: "key_file",
            path: key_file.clone(),
            source,
        })?;
        let provider = ring_provider();
        let builder = rustls::ServerConfig::builder_with_provider(provider.clone())
            .with_safe_default_protocol_versions()?;
        let builder = match (self.client_auth, &self.client_ca_file) {
            (ClientAuth::None, _) => builder.with_no_client_auth(),
            (auth, Some(ca_file)) => {
                let mut roots = RootCertStore::empty();
                for ca in certificates("client_ca_file", ca_file)? {
                    roots.add(ca).map_err(|source| TlsError::ClientCa {
                        path: ca_file.clone(),
                        source,
                    })?;
                }
                let verifier =
                    WebPkiClientVerifier::builder_with_provider(Arc::new(roots), provider);
                let verifier = match auth {
                    ClientAuth::Optional => verifier.allow_unauthenticated(),
                    _ => verifier,
                };
                builder.with_client_cert_verifier(verifier.build()?)
            }
            (_, None) => {
                return Err(TlsError::Incomplete(
                    "client_auth asks for client certificates but client_ca_file is not set",
                ));
            }
        };
        let mut config = builder.with_single_cert(chain, key)?;
        config.alpn_protocols = vec![b"h2".to_vec(), b"http/1.1".to_vec()];
        Ok(Some(Arc::new(config)))
    }

    /// Logs whether TLS and client certificates are on (once, at start-up).
    pub fn log_mode(&self) {
        match &self.cert_file {
            None => {
                tracing::info!("TLS off (server.tls.cert_file not set): plain HTTP/1.1 and h2c")
            }
            Some(cert) => tracing::info!(
                cert_file = %cert.display(),
                client_auth = self.client_auth.as_str(),
                mtls = self.client_auth != ClientAuth::None,
                "TLS on: HTTP/1.1 and h2 negotiated by ALPN"
            ),
        }
    }
}

/// rustls' ring provider (its default cipher suites and key exchange groups), chosen over
/// aws-lc-rs so the build needs no cmake or NASM. rustls 0.23.48 deprecates this
/// constructor because ring has no post-quantum key exchange; TLS is still TLS 1.2/1.3
/// with X25519, P-256 and P-384.
#[allow(deprecated)]
pub fn ring_provider() -> Arc<rustls::crypto::CryptoProvider> {
    Arc::new(rustls::crypto::ring::default_provider())
}

/// Every certificate in the PEM file `path` (the config key `key`, for errors); at least
/// one.
fn certificates(key: &'static str, path: &Path) -> Result<Vec<CertificateDer<'static>>, TlsError> {
    let pem = |source| TlsError::Pem {
        key,
        path: path.to_path_buf(),
        source,
    };
    let certs = CertificateDer::pem_file_iter(path)
        .map_err(pem)?
        .collect::<Result<Vec<_>, _>>()
        .map_err(pem)?;
    if certs.is_empty() {
        return Err(TlsError::NoCertificate {
            key,
            path: path.to_path_buf(),
        });
    }
    Ok(certs)
}

/// Finished handshakes waiting for `axum::serve` to take them.
const HANDSHAKEN_BACKLOG: usize = 64;

/// A TCP listener whose connections come out TLS-terminated: a task accepts TCP
/// connections and runs each handshake in a task of its own (bounded by
/// `handshake_timeout_s`), so a slow or broken client delays nobody; a failed or timed-out
/// handshake is logged at debug and the connection dropped. Dropping the listener (as
/// `axum::serve` does when its shutdown signal fires) stops the accept task, which closes
/// the TCP listener and abandons handshakes still under way.
pub struct TlsListener {
    local_addr: SocketAddr,
    handshaken: mpsc::Receiver<(TlsStream<TcpStream>, SocketAddr)>,
}

impl TlsListener {
    pub fn new(
        tcp: TcpListener,
        config: Arc<rustls::ServerConfig>,
        handshake_timeout: Duration,
    ) -> std::io::Result<Self> {
        let local_addr = tcp.local_addr()?;
        let (tx, handshaken) = mpsc::channel(HANDSHAKEN_BACKLOG);
        tokio::spawn(accept_loop(
            tcp,
            TlsAcceptor::from(config),
            handshake_timeout,
            tx,
        ));
        Ok(Self {
            local_addr,
            handshaken,
        })
    }
}

impl axum::serve::Listener for TlsListener {
    type Io = TlsStream<TcpStream>;
    type Addr = SocketAddr;

    /// The next connection whose handshake succeeded. The accept task only ends when this
    /// listener is dropped, so `recv` returning `None` cannot happen while it is polled;
    /// should it, this waits forever, as a TCP listener's accept does.
    async fn accept(&mut self) -> (Self::Io, Self::Addr) {
        match self.handshaken.recv().await {
            Some(connection) => connection,
            None => std::future::pending().await,
        }
    }

    fn local_addr(&self) -> std::io::Result<Self::Addr> {
        Ok(self.local_addr)
    }
}

/// Accepts TCP connections (axum's accept: connection errors are skipped, others logged
/// and retried after a second) and spawns a handshake for each, until the receiving
/// [`TlsListener`] is dropped; the handshakes under way then are aborted with their set.
async fn accept_loop(
    mut tcp: TcpListener,
    acceptor: TlsAcceptor,
    handshake_timeout: Duration,
    tx: mpsc::Sender<(TlsStream<TcpStream>, SocketAddr)>,
) {
    let mut handshakes = JoinSet::new();
    loop {
        tokio::select! {
            () = tx.closed() => return,
            (stream, peer) = axum::serve::Listener::accept(&mut tcp) => {
                super::no_delay(&stream);
                handshakes.spawn(handshake(
                    acceptor.clone(),
                    stream,
                    peer,
                    handshake_timeout,
                    tx.clone(),
                ));
            }
            Some(_) = handshakes.join_next(), if !handshakes.is_empty() => {}
        }
    }
}

/// One handshake, at most `timeout` long; a finished connection goes to the listener.
async fn handshake(
    acceptor: TlsAcceptor,
    stream: TcpStream,
    peer: SocketAddr,
    timeout: Duration,
    tx: mpsc::Sender<(TlsStream<TcpStream>, SocketAddr)>,
) {
    match tokio::time::timeout(timeout, acceptor.accept(stream)).await {
        Ok(Ok(tls)) => {
            let (_, session) = tls.get_ref();
            tracing::debug!(
                %peer,
                alpn = session
                    .alpn_protocol()
                    .map(String::from_utf8_lossy)
                    .as_deref()
                    .unwrap_or("none"),
                client_certificate = session.peer_certificates().is_some(),
                "TLS handshake done"
            );
            // Err: the listener is gone (shutting down); the connection is dropped.
            let _ = tx.send((tls, peer)).await;
        }
        Ok(Err(e)) => tracing::debug!(%peer, error = %e, "TLS handshake failed"),
        Err(_) => tracing::debug!(
            %peer,
            timeout_s = timeout.as_secs_f64(),
            "TLS handshake timed out"
        ),
    }
}

#[cfg(test)]
#[allow(clippy::result_large_err)] // figment::Jail's closures return figment::Error.
mod tests {
    use super::*;
    use crate::config::Config;

    fn self_signed() -> rcgen::CertifiedKey<rcgen::KeyPair> {
        rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).unwrap()
    }

    #[test]
    fn files_named_by_env_load_with_both_alpn_protocols() {
        figment::Jail::expect_with(|jail| {
            let key = self_signed();
            jail.create_file("cert.pem", &key.cert.pem())?;
            jail.create_file("key.pem", &key.signing_key.serialize_pem())?;
            jail.set_env("SGNAV__SERVER__TLS__CERT_FILE", "cert.pem");
            jail.set_env("SGNAV__SERVER__TLS__KEY_FILE", "key.pem");
            let c = Config::load(None).map_err(|e| e.to_string())?;
            assert_eq!(c.server.tls.cert_file, Some(PathBuf::from("cert.pem")));
            let server = c.server.tls.server_config().unwrap().unwrap();
            assert_eq!(
                server.alpn_protocols,
                vec![b"h2".to_vec(), b"http/1.1".to_vec()]
            );
            // A key that is not the certificate's.
            jail.create_file("other.pem", &self_signed().signing_key.serialize_pem())?;
            jail.set_env("SGNAV__SERVER__TLS__KEY_FILE", "other.pem");
            let err = Config::load(None).err().ok_or("should fail")?.to_string();
            assert!(err.contains("server.tls.cert_file and key_file"), "{err}");
            Ok(())
        });
    }

    #[test]
    fn off_by_default() {
        let c = TlsConfig::default();
        assert!(!c.enabled());
        assert!(c.problems().is_empty());
        assert!(matches!(c.server_config(), Ok(None)));
    }

    #[test]
    fn keys_that_need_each_other_are_listed() {
        let only_cert = TlsConfig {
            cert_file: Some("/nonexistent/cert.pem".into()),
            ..TlsConfig::default()
        };
        let p = only_cert.problems().join("; ");
        assert!(p.contains("server.tls.key_file is not"), "{p}");

        let mtls_without_ca = TlsConfig {
            cert_file: Some("c.pem".into()),
            key_file: Some("k.pem".into()),
            client_auth: ClientAuth::Required,
            ..TlsConfig::default()
        };
        let p = mtls_without_ca.problems().join("; ");
        assert!(
            p.contains("client_auth is required but server.tls.client_ca_file is not set"),
            "{p}"
        );

        let ca_without_auth = TlsConfig {
            cert_file: Some("c.pem".into()),
            key_file: Some("k.pem".into()),
            client_ca_file: Some("ca.pem".into()),
            ..TlsConfig::default()
        };
        let p = ca_without_auth.problems().join("; ");
        assert!(p.contains("client_auth is none"), "{p}");

        let mtls_without_tls = TlsConfig {
            client_auth: ClientAuth::Optional,
            client_ca_file: Some("ca.pem".into()),
            ..TlsConfig::default()
        };
        let p = mtls_without_tls.problems().join("; ");
        assert!(p.contains("(TLS is off)"), "{p}");
    }

    #[test]
    fn missing_files_are_named() {
        let c = TlsConfig {
            cert_file: Some("/nonexistent/cert.pem".into()),
            key_file: Some("/nonexistent/key.pem".into()),
            ..TlsConfig::default()
        };
        let p = c.problems().join("; ");
        assert!(
            p.contains("server.tls.cert_file /nonexistent/cert.pem"),
            "{p}"
        );
    }

    #[test]
    fn env_overrides_and_validate_lists_tls_problems() {
        figment::Jail::expect_with(|jail| {
            jail.set_env("SGNAV__SERVER__TLS__CERT_FILE", "/nonexistent/cert.pem");
            jail.set_env("SGNAV__SERVER__TLS__CLIENT_AUTH", "optional");
            jail.set_env("SGNAV__MAP__CELL_M", "-1");
            let err = Config::load(None).err().ok_or("should fail")?.to_string();
            assert!(err.contains("map.cell_m"), "{err}");
            assert!(err.contains("server.tls.key_file is not"), "{err}");
            assert!(
                err.contains("client_auth is optional but server.tls.client_ca_file"),
                "{err}"
            );
            jail.set_env("SGNAV__SERVER__TLS__CLIENT_AUTH", "sometimes");
            assert!(Config::load(None).is_err());
            Ok(())
        });
    }

    /// A client that connects and never speaks is dropped when the handshake timeout is
    /// over, with nothing handed to the listener. Paused (virtual) time: the timeout's
    /// timer is the only one, so the runtime jumps to it.
    #[tokio::test(start_paused = true)]
    async fn a_silent_client_is_dropped_after_the_handshake_timeout() {
        let key = self_signed();
        let config = rustls::ServerConfig::builder_with_provider(ring_provider())
            .with_safe_default_protocol_versions()
            .unwrap()
            .with_no_client_auth()
            .with_single_cert(
                vec![key.cert.der().clone()],
                PrivateKeyDer::Pkcs8(key.signing_key.serialize_der().into()),
            )
            .unwrap();
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let _silent = TcpStream::connect(listener.local_addr().unwrap())
            .await
            .unwrap();
        let (stream, peer) = listener.accept().await.unwrap();
        let (tx, mut rx) = mpsc::channel(1);
        let timeout = Duration::from_secs(10);
        let started = tokio::time::Instant::now();
        handshake(
            TlsAcceptor::from(Arc::new(config)),
            stream,
            peer,
            timeout,
            tx,
        )
        .await;
        assert!(started.elapsed() >= timeout, "ended by the timeout");
        assert!(rx.try_recv().is_err(), "nothing handed to the listener");
    }

    #[test]
    fn default_config_loads_with_tls_off() {
        figment::Jail::expect_with(|_| {
            let c = Config::load(None).map_err(|e| e.to_string())?;
            assert_eq!(c.server.tls, TlsConfig::default());
            Ok(())
        });
    }
}
