//! TLS on the one port against the real server: every test makes its own CA, a server
//! certificate for `localhost` and 127.0.0.1, and client certificates (rcgen), trusts only
//! that CA, and checks HTTPS over HTTP/1.1 and h2, gRPC over TLS, the protocol ALPN
//! chooses, refused handshakes, both client-certificate modes, and the graceful shutdown.

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::world::{Robot, Room};
use common::{
    TestServer, camera, create_session, frame_json, hang_guard, post_frame, session_body,
    until_frames_handed_to_actors,
};
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer, ServerName};
use serde_json::json;
use sgnav::api::pb;
use sgnav::api::tls::ClientAuth;
use sgnav::config::Config;
use std::path::PathBuf;
use std::sync::Arc;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Identity};
use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;

/// A certificate and its private key, both PEM.
struct CertKey {
    cert_pem: String,
    key_pem: String,
}

impl CertKey {
    /// Certificate then key in one PEM text, as `reqwest::Identity::from_pem` takes them.
    fn identity_pem(&self) -> String {
        format!("{}{}", self.cert_pem, self.key_pem)
    }
}

/// A certificate authority that signs leaf certificates.
struct Ca {
    pem: String,
    issuer: Issuer<'static, KeyPair>,
}

impl Ca {
    fn new(name: &str) -> Self {
        let mut params = CertificateParams::new(Vec::<String>::new()).unwrap();
        params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        params.distinguished_name.push(DnType::CommonName, name);
        params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
        let key = KeyPair::generate().unwrap();
        let pem = params.self_signed(&key).unwrap().pem();
        Self {
            pem,
            issuer: Issuer::new(params, key),
        }
    }

    /// A leaf certificate for `names` (DNS names or IP addresses; the first is its common
    /// name) usable for `usage`.
    fn sign(&self, names: &[&str], usage: ExtendedKeyUsagePurpose) -> CertKey {
        let sans: Vec<String> = names.iter().map(ToString::to_string).collect();
        let mut params = CertificateParams::new(sans).unwrap();
        params
            .distinguished_name
            .push(DnType::CommonName, names.first().copied().unwrap_or("leaf"));
        params.extended_key_usages = vec![usage];
        let key = KeyPair::generate().unwrap();
        let cert = params.signed_by(&key, &self.issuer).unwrap();
        CertKey {
            cert_pem: cert.pem(),
            key_pem: key.serialize_pem(),
        }
    }
}

/// The test's PKI: the CA the server trusts and is signed by, a robot's client certificate
/// from it, and an intruder's client certificate from another CA. The server's files are
/// written to a fresh temp directory.
struct Pki {
    dir: PathBuf,
    ca_pem: String,
    other_ca_pem: String,
    robot: CertKey,
    intruder: CertKey,
    cert_file: PathBuf,
    key_file: PathBuf,
    client_ca_file: PathBuf,
}

impl Pki {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("sgnav-tls-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        let ca = Ca::new("sgnav test CA");
        let other = Ca::new("someone else's CA");
        let server = ca.sign(
            &["localhost", "127.0.0.1"],
            ExtendedKeyUsagePurpose::ServerAuth,
        );
        let write = |file: &str, text: &str| {
            let path = dir.join(file);
            std::fs::write(&path, text).expect("write PEM");
            path
        };
        Self {
            cert_file: write("server.pem", &server.cert_pem),
            key_file: write("server.key", &server.key_pem),
            client_ca_file: write("client-ca.pem", &ca.pem),
            robot: ca.sign(&["robot-7"], ExtendedKeyUsagePurpose::ClientAuth),
            intruder: other.sign(&["robot-7"], ExtendedKeyUsagePurpose::ClientAuth),
            ca_pem: ca.pem,
            other_ca_pem: other.pem,
            dir,
        }
    }

    /// Starts the real server with TLS from this PKI and `client_auth`; its own reads
    /// (metrics) go through a client that trusts the CA.
    async fn server(&self, client_auth: ClientAuth) -> TestServer {
        let tls = |cfg: &mut Config| {
            cfg.server.tls.cert_file = Some(self.cert_file.clone());
            cfg.server.tls.key_file = Some(self.key_file.clone());
            cfg.server.tls.client_auth = client_auth;
            if client_auth != ClientAuth::None {
                cfg.server.tls.client_ca_file = Some(self.client_ca_file.clone());
            }
        };
        let server = TestServer::start(tls).await;
        assert!(server.base.starts_with("https://"), "{}", server.base);
        server.with_client(https(&self.ca_pem, Some(&self.robot), Http::Negotiated))
    }
}

impl Drop for Pki {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Which HTTP versions an HTTPS client offers by ALPN.
#[derive(Clone, Copy)]
enum Http {
    /// `h2` and `http/1.1`.
    Negotiated,
    /// `http/1.1` only.
    Http1Only,
}

impl Http {
    /// The HTTP version the server answers such a client in.
    fn version(self) -> reqwest::Version {
        match self {
            Self::Negotiated => reqwest::Version::HTTP_2,
            Self::Http1Only => reqwest::Version::HTTP_11,
        }
    }
}

/// An HTTPS client that trusts only `ca_pem` and shows `identity` if given.
fn https(ca_pem: &str, identity: Option<&CertKey>, http: Http) -> reqwest::Client {
    let mut b = reqwest::Client::builder()
        .use_rustls_tls()
        .tls_built_in_root_certs(false)
        .add_root_certificate(reqwest::Certificate::from_pem(ca_pem.as_bytes()).unwrap());
    if let Some(id) = identity {
        b = b.identity(reqwest::Identity::from_pem(id.identity_pem().as_bytes()).unwrap());
    }
    if let Http::Http1Only = http {
        b = b.http1_only();
    }
    b.build().unwrap()
}

/// `GET /healthz` with `client`: its status and HTTP version, or the error's text.
async fn healthz(
    client: &reqwest::Client,
    server: &TestServer,
) -> Result<(u16, reqwest::Version), String> {
    client
        .get(server.url("/healthz"))
        .send()
        .await
        .map(|r| (r.status().as_u16(), r.version()))
        .map_err(|e| format!("{e:?}"))
}

/// A gRPC channel over TLS trusting `ca_pem` (server name `localhost`), showing
/// `identity` if given.
async fn grpc_channel(
    server: &TestServer,
    ca_pem: &str,
    identity: Option<&CertKey>,
) -> Result<Channel, tonic::transport::Error> {
    let mut tls = ClientTlsConfig::new()
        .ca_certificate(Certificate::from_pem(ca_pem))
        .domain_name("localhost");
    if let Some(id) = identity {
        tls = tls.identity(Identity::from_pem(&id.cert_pem, &id.key_pem));
    }
    Channel::from_shared(server.base.clone())
        .unwrap()
        .tls_config(tls)?
        .connect()
        .await
}

/// The gRPC health of `sgnav.v1.Navigator` over TLS, or why there is none (the channel
/// or the call failed: with TLS 1.3 a refused client certificate shows on the first call).
async fn grpc_health(
    server: &TestServer,
    ca_pem: &str,
    identity: Option<&CertKey>,
) -> Result<i32, String> {
    let channel = grpc_channel(server, ca_pem, identity)
        .await
        .map_err(|e| format!("connect: {e:?}"))?;
    HealthClient::new(channel)
        .check(HealthCheckRequest {
            service: "sgnav.v1.Navigator".to_string(),
        })
        .await
        .map(|r| r.into_inner().status)
        .map_err(|e| format!("call: {e:?}"))
}

/// A raw TLS connection (tokio-rustls, trusting the test CA) offering `alpn` and showing
/// `identity` if given; the protocol the server chose, and the stream.
async fn tls_connect(
    server: &TestServer,
    pki: &Pki,
    alpn: &[&[u8]],
    identity: Option<&CertKey>,
) -> (Option<Vec<u8>>, tokio_rustls::client::TlsStream<TcpStream>) {
    let mut roots = rustls::RootCertStore::empty();
    roots
        .add(CertificateDer::from_pem_slice(pki.ca_pem.as_bytes()).unwrap())
        .unwrap();
    let builder = rustls::ClientConfig::builder_with_provider(sgnav::api::tls::ring_provider())
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_root_certificates(roots);
    let mut cfg = match identity {
        None => builder.with_no_client_auth(),
        Some(id) => builder
            .with_client_auth_cert(
                vec![CertificateDer::from_pem_slice(id.cert_pem.as_bytes()).unwrap()],
                PrivateKeyDer::from_pem_slice(id.key_pem.as_bytes()).unwrap(),
            )
            .unwrap(),
    };
    cfg.alpn_protocols = alpn.iter().map(|p| p.to_vec()).collect();
    let tcp = TcpStream::connect(server.addr).await.unwrap();
    let tls = tokio_rustls::TlsConnector::from(Arc::new(cfg))
        .connect(ServerName::try_from("localhost").unwrap(), tcp)
        .await
        .expect("client side of the handshake");
    let chosen = tls.get_ref().1.alpn_protocol().map(<[u8]>::to_vec);
    (chosen, tls)
}

/// Why the server refused a TLS 1.3 client showing `identity`: the client's side of the
/// handshake completes before the server has checked its certificate, so the refusal is
/// the alert the first read returns.
async fn refusal(server: &TestServer, pki: &Pki, identity: Option<&CertKey>) -> String {
    let (_, mut tls) = tls_connect(server, pki, &[b"h2"], identity).await;
    let mut byte = [0u8; 1];
    match tls.read(&mut byte).await {
        Ok(n) => panic!("the server did not refuse the client: read {n} bytes"),
        Err(e) => e.to_string(),
    }
}

/// Asserts that a client trusting the test CA and showing `identity` is served:
/// `/healthz` over HTTPS in the HTTP version `http` leads to, and gRPC health over TLS.
async fn assert_served(server: &TestServer, pki: &Pki, identity: Option<&CertKey>, http: Http) {
    let client = https(&pki.ca_pem, identity, http);
    assert_eq!(healthz(&client, server).await, Ok((200, http.version())));
    assert_eq!(
        grpc_health(server, &pki.ca_pem, identity).await,
        Ok(ServingStatus::Serving as i32)
    );
}

/// Asserts that the server refuses a client showing `identity`: HTTPS and gRPC fail, and
/// a raw connection reads the TLS alert `alert`.
async fn assert_refused(server: &TestServer, pki: &Pki, identity: Option<&CertKey>, alert: &str) {
    let client = https(&pki.ca_pem, identity, Http::Negotiated);
    assert!(healthz(&client, server).await.is_err());
    assert!(grpc_health(server, &pki.ca_pem, identity).await.is_err());
    let why = refusal(server, pki, identity).await;
    assert!(why.contains(alert), "{why}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn https_and_grpc_share_the_port_by_alpn() {
    let pki = Pki::new("share");
    let server = pki.server(ClientAuth::None).await;

    // REST over HTTP/1.1: health, a session and one frame.
    let http1 = https(&pki.ca_pem, None, Http::Http1Only);
    assert_eq!(
        healthz(&http1, &server).await,
        Ok((200, reqwest::Version::HTTP_11))
    );
    let id = create_session(&http1, &server, "a chair", "fbe").await;
    let d = post_frame(
        &http1,
        &server,
        &id,
        1,
        &Robot::new([-2.0, -1.5], 0.3),
        &Room::simple(),
    )
    .await;
    assert!(d["action"].is_string(), "{d}");

    // REST over h2 when the client offers it, and gRPC over TLS (h2): health, and a
    // session created.
    assert_served(&server, &pki, None, Http::Negotiated).await;
    let request: sgnav_client::wire::CreateSessionRequest =
        serde_json::from_value(session_body("a bed", "fbe")).unwrap();
    let channel = grpc_channel(&server, &pki.ca_pem, None).await.unwrap();
    let session = pb::navigator_client::NavigatorClient::new(channel)
        .create_session(sgnav_client::convert::create_request_to_pb(&request))
        .await
        .expect("CreateSession over TLS")
        .into_inner();
    assert!(!session.session_id.is_empty());
    assert_eq!(session.goal, "a bed");

    // ALPN: the server prefers h2, falls back to http/1.1, and serves HTTP/1.1 to a client
    // that offers nothing.
    let (chosen, _) = tls_connect(&server, &pki, &[b"h2", b"http/1.1"], None).await;
    assert_eq!(chosen.as_deref(), Some(&b"h2"[..]));
    let (chosen, _) = tls_connect(&server, &pki, &[b"http/1.1"], None).await;
    assert_eq!(chosen.as_deref(), Some(&b"http/1.1"[..]));
    let (chosen, mut tls) = tls_connect(&server, &pki, &[], None).await;
    assert_eq!(chosen, None);
    tls.write_all(b"GET /healthz HTTP/1.1\r\nhost: localhost\r\nconnection: close\r\n\r\n")
        .await
        .unwrap();
    let mut reply = Vec::new();
    tls.read_to_end(&mut reply).await.unwrap();
    let reply = String::from_utf8_lossy(&reply);
    assert!(reply.starts_with("HTTP/1.1 200"), "{reply}");

    server.stop().await.expect("clean stop");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refused_handshakes_do_not_stop_the_server() {
    let pki = Pki::new("refused");
    let server = pki.server(ClientAuth::None).await;

    // A client that trusts another CA refuses the server's certificate.
    let stranger = https(&pki.other_ca_pem, None, Http::Negotiated);
    let err = healthz(&stranger, &server).await.expect_err("untrusted");
    assert!(err.contains("UnknownIssuer"), "{err}");
    assert!(grpc_health(&server, &pki.other_ca_pem, None).await.is_err());
    // Plain HTTP on the TLS port, and bytes that are no TLS at all.
    let plain = reqwest::Client::new();
    assert!(
        plain
            .get(format!("http://{}/healthz", server.addr))
            .send()
            .await
            .is_err()
    );
    let mut junk = TcpStream::connect(server.addr).await.unwrap();
    junk.write_all(b"\x16\x03\x01\x00\x05hello").await.unwrap();
    let mut rest = Vec::new();
    let _ = junk.read_to_end(&mut rest).await;

    // The server goes on serving.
    assert_served(&server, &pki, None, Http::Negotiated).await;
    server.stop().await.expect("clean stop");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn client_certificates_required() {
    let pki = Pki::new("required");
    let server = pki.server(ClientAuth::Required).await;
    assert_refused(&server, &pki, None, "CertificateRequired").await;
    assert_refused(&server, &pki, Some(&pki.intruder), "UnknownCA").await;
    assert_served(&server, &pki, Some(&pki.robot), Http::Http1Only).await;
    assert_served(&server, &pki, Some(&pki.robot), Http::Negotiated).await;
    server.stop().await.expect("clean stop");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn client_certificates_optional() {
    let pki = Pki::new("optional");
    let server = pki.server(ClientAuth::Optional).await;
    assert_served(&server, &pki, None, Http::Negotiated).await;
    assert_served(&server, &pki, Some(&pki.robot), Http::Negotiated).await;
    assert_refused(&server, &pki, Some(&pki.intruder), "UnknownCA").await;
    assert_served(&server, &pki, None, Http::Http1Only).await;
    server.stop().await.expect("clean stop");
}

/// The graceful shutdown over TLS: a frame in flight (its actor stalled by fault
/// injection) when the shutdown begins is still answered over its h2 connection, an idle
/// gRPC connection does not hold the server up, the serve future returns and the port
/// closes.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn graceful_shutdown_over_tls() {
    let pki = Pki::new("shutdown");
    let mut server = pki.server(ClientAuth::None).await;
    let client = https(&pki.ca_pem, None, Http::Negotiated);
    let id = create_session(&client, &server, "a chair", "fbe").await;
    let idle_grpc = grpc_channel(&server, &pki.ca_pem, None).await.unwrap();
    assert_eq!(
        HealthClient::new(idle_grpc.clone())
            .check(HealthCheckRequest::default())
            .await
            .expect("health")
            .into_inner()
            .status,
        ServingStatus::Serving as i32
    );

    let mut frame = frame_json(
        1,
        &Robot::new([-2.0, -1.5], 0.3),
        &Room::simple(),
        &camera(),
    );
    frame["detections"].as_array_mut().unwrap().push(json!({
        "label": sgnav::session::FAULT_INJECTION_STALL_LABEL,
        "score": 0.5,
        "bbox": [1, 1, 5, 5],
    }));
    let in_flight = tokio::spawn({
        let (client, url) = (
            client.clone(),
            server.url(&format!("/v1/sessions/{id}/frames")),
        );
        async move { client.post(url).json(&frame).send().await }
    });
    until_frames_handed_to_actors(&server, 1).await;
    assert!(
        !in_flight.is_finished(),
        "the frame must still be in flight when the shutdown begins"
    );
    let stopping = server.begin_stop().expect("server task");

    let resp = hang_guard("the in-flight frame", in_flight)
        .await
        .expect("join")
        .expect("the in-flight request completes");
    assert_eq!(resp.status(), 200);
    assert_eq!(resp.version(), reqwest::Version::HTTP_2);
    hang_guard("the serve future", stopping)
        .await
        .expect("join")
        .expect("clean stop");
    assert!(
        healthz(&https(&pki.ca_pem, None, Http::Negotiated), &server)
            .await
            .is_err(),
        "port closed"
    );
    drop(idle_grpc);
}
