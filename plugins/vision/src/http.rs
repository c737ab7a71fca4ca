//! The HTTP transport the model-server clients share: one pooled agent with https (rustls,
//! ring, the platform's trust store or a configured CA), extra headers and a bearer token,
//! one timeout per attempt, and bounded retries of what a retry can fix.

use crate::server::ServerError;
use std::sync::Arc;
use std::time::Duration;
use ureq::tls::{Certificate, PemItem, RootCerts, TlsConfig, TlsProvider};

/// How to reach a server, beyond its URL.
#[derive(Clone, PartialEq, Default)]
pub struct Connection {
    /// Extra request headers (an API key header, a routing header), sent on every request.
    /// Their values are never shown (`Debug` prints the names only).
    pub headers: Vec<(String, String)>,
    /// Sent as `Authorization: Bearer <token>`. Never shown in errors or `Debug` output.
    pub bearer_token: Option<String>,
    /// Certificates to trust instead of the platform's store (a lab's own CA).
    pub ca: Option<CaCertificates>,
    /// Further attempts after a refused or reset connection or a 429/502/503/504 answer.
    pub retries: u32,
}

/// Names only: a header's value may be an API key.
impl std::fmt::Debug for Connection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let names: Vec<&str> = self.headers.iter().map(|(n, _)| n.as_str()).collect();
        f.debug_struct("Connection")
            .field("headers", &names)
            .field(
                "bearer_token",
                &self.bearer_token.as_ref().map(|_| "<redacted>"),
            )
            .field("ca", &self.ca)
            .field("retries", &self.retries)
            .finish()
    }
}

/// The most an answer's body may be: a detection answer is kilobytes; a runaway server must
/// not fill memory.
const MAX_BODY_BYTES: u64 = 64 << 20;

/// The most retries a configuration may ask for: each can cost a whole timeout.
pub const MAX_RETRIES: u32 = 5;

/// The wait before retry `n` (0-based): 100 ms, doubling, at most 1.6 s.
fn backoff(n: u32) -> Duration {
    Duration::from_millis(100 << n.min(4))
}

/// A status a retry can fix: the server is busy or restarting, or a proxy lost it.
fn retryable_status(status: u16) -> bool {
    matches!(status, 429 | 502 | 503 | 504)
}

/// A transport failure a retry can fix: nothing listened yet, or the connection dropped.
fn retryable_error(error: &ureq::Error) -> bool {
    use std::io::ErrorKind::*;
    match error {
        ureq::Error::Io(e) => matches!(
            e.kind(),
            ConnectionRefused | ConnectionReset | ConnectionAborted | BrokenPipe | UnexpectedEof
        ),
        ureq::Error::ConnectionFailed => true,
        _ => false,
    }
}

/// An answer: its status and body (whatever the status: the server's message matters).
pub(crate) struct Reply {
    pub status: u16,
    pub body: String,
}

impl Reply {
    /// The body of a 2xx answer; any other status is [`ServerError::Status`] with the start
    /// of the body (the server's message).
    pub fn ok_or_status(self, url: &str) -> Result<String, ServerError> {
        if (200..300).contains(&self.status) {
            Ok(self.body)
        } else {
            Err(ServerError::Status {
                url: url.to_string(),
                status: self.status,
                body: crate::server::excerpt(&self.body, 200),
            })
        }
    }
}

/// The certificates of a CA file, parsed once when the config is read (so that building the
/// agent cannot fail on them).
#[derive(Clone)]
pub struct CaCertificates(Arc<Vec<Certificate<'static>>>);

impl CaCertificates {
    /// The certificates of PEM text: an error when it holds none or is not PEM.
    pub fn from_pem(pem: &[u8]) -> Result<CaCertificates, String> {
        let mut certs = Vec::new();
        for item in ureq::tls::parse_pem(pem) {
            match item {
                Ok(PemItem::Certificate(cert)) => certs.push(cert),
                Ok(_) => {}
                Err(e) => return Err(format!("the CA file is not PEM: {e}")),
            }
        }
        if certs.is_empty() {
            return Err("the CA file holds no certificate".to_string());
        }
        Ok(CaCertificates(Arc::new(certs)))
    }
}

/// The same certificates, by their DER bytes.
impl PartialEq for CaCertificates {
    fn eq(&self, other: &Self) -> bool {
        self.0.len() == other.0.len()
            && self
                .0
                .iter()
                .zip(other.0.iter())
                .all(|(a, b)| a.der() == b.der())
    }
}

impl std::fmt::Debug for CaCertificates {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} CA certificate(s)", self.0.len())
    }
}

/// The agent and what every request carries.
#[derive(Debug)]
pub(crate) struct Http {
    agent: ureq::Agent,
    connection: Connection,
    timeout: Duration,
}

impl Http {
    /// Builds the agent for the server at `url` (an https URL allows https only).
    pub fn new(url: &str, connection: &Connection, timeout: Duration) -> Http {
        let roots = match &connection.ca {
            None => RootCerts::PlatformVerifier,
            Some(ca) => RootCerts::Specific(ca.0.clone()),
        };
        // rustls deprecates ring's provider only to steer users to aws-lc-rs (post-quantum key
        // exchange), the large C build this workspace avoids (as trex-cog's client does).
        #[allow(deprecated)]
        let provider = Arc::new(rustls::crypto::ring::default_provider());
        let tls = TlsConfig::builder()
            .provider(TlsProvider::Rustls)
            .unversioned_rustls_crypto_provider(provider)
            .root_certs(roots)
            .build();
        let agent = ureq::Agent::config_builder()
            .timeout_global(Some(timeout))
            // Read 4xx/5xx bodies ourselves: the server's message is the useful part.
            .http_status_as_error(false)
            // A model server is local infrastructure; an HTTP_PROXY set for internet access
            // must not capture it.
            .proxy(None)
            // No redirects: ureq would carry the configured headers (an API key) to wherever
            // a 30x points, and turn the infer POST into a GET. A 3xx is reported instead.
            .max_redirects(0)
            .max_redirects_will_error(false)
            .https_only(url.trim().to_ascii_lowercase().starts_with("https://"))
            .tls_config(tls)
            .build()
            .new_agent();
        Http {
            agent,
            connection: connection.clone(),
            timeout,
        }
    }

    /// `GET url`.
    pub fn get(&self, url: &str) -> Result<Reply, ServerError> {
        self.with_retries(url, || self.with_headers(self.agent.get(url)).call())
    }

    /// `POST url` with a JSON body (already serialised: a retry sends the same bytes).
    pub fn post_json(&self, url: &str, json: &[u8]) -> Result<Reply, ServerError> {
        self.with_retries(url, || {
            self.with_headers(self.agent.post(url))
                .header("content-type", "application/json")
                .send(json)
        })
    }

    fn with_headers<B>(&self, mut request: ureq::RequestBuilder<B>) -> ureq::RequestBuilder<B> {
        for (name, value) in &self.connection.headers {
            request = request.header(name, value);
        }
        if let Some(token) = &self.connection.bearer_token {
            request = request.header("authorization", format!("Bearer {token}"));
        }
        request
    }

    fn with_retries(
        &self,
        url: &str,
        send: impl Fn() -> Result<ureq::http::Response<ureq::Body>, ureq::Error>,
    ) -> Result<Reply, ServerError> {
        let mut attempt = 0;
        loop {
            let outcome = send().and_then(|mut response| {
                let status = response.status().as_u16();
                let body = response
                    .body_mut()
                    .with_config()
                    .limit(MAX_BODY_BYTES)
                    .read_to_string()?;
                Ok(Reply { status, body })
            });
            let retry = match &outcome {
                Ok(reply) => retryable_status(reply.status),
                Err(e) => retryable_error(e),
            };
            if !retry || attempt >= self.connection.retries {
                return outcome.map_err(|e| self.transport_error(url, e, attempt + 1));
            }
            std::thread::sleep(backoff(attempt));
            attempt += 1;
        }
    }

    fn transport_error(&self, url: &str, error: ureq::Error, attempts: u32) -> ServerError {
        let url = url.to_string();
        match error {
            ureq::Error::Timeout(_) => ServerError::Timeout {
                url,
                seconds: self.timeout.as_secs_f64(),
            },
            other => ServerError::Unreachable {
                url,
                attempts,
                source: other,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_and_is_capped() {
        let waits: Vec<u128> = (0..7).map(|n| backoff(n).as_millis()).collect();
        assert_eq!(waits, [100, 200, 400, 800, 1600, 1600, 1600]);
    }

    #[test]
    fn only_what_a_retry_can_fix_is_retried() {
        assert!(retryable_status(503) && retryable_status(429));
        assert!(!retryable_status(500) && !retryable_status(401) && !retryable_status(200));
        let refused = ureq::Error::Io(std::io::ErrorKind::ConnectionRefused.into());
        assert!(retryable_error(&refused));
        assert!(!retryable_error(&ureq::Error::HostNotFound));
    }

    #[test]
    fn debug_output_shows_no_secret() {
        let connection = Connection {
            headers: vec![("X-Api-Key".into(), "key-123".into())],
            bearer_token: Some("tok-456".into()),
            ca: None,
            retries: 1,
        };
        let http = Http::new("http://x", &connection, Duration::from_secs(1));
        let shown = format!("{connection:?} {http:?}");
        assert!(
            shown.contains("X-Api-Key") && shown.contains("<redacted>"),
            "{shown}"
        );
        assert!(
            !shown.contains("key-123") && !shown.contains("tok-456"),
            "{shown}"
        );
    }

    #[test]
    fn a_ca_file_without_a_certificate_is_refused() {
        let err = CaCertificates::from_pem(b"not pem at all").unwrap_err();
        assert!(err.contains("no certificate"), "{err}");
        let err = CaCertificates::from_pem(b"").unwrap_err();
        assert!(err.contains("no certificate"), "{err}");
    }
}
