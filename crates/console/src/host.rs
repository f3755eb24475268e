//! The Host allow-list: the console answers only requests addressed to it by a name it
//! knows. A page on another site can make the crew's browser send requests to the console
//! under the other site's own name (DNS rebinding: `evil.example` resolving to the boat's
//! address); such a request carries `Host: evil.example` and gets 421 Misdirected Request on
//! every route, so the page never reads the live state or the camera.
//!
//! Allowed: the bound address (with or without its port), `localhost`, `127.0.0.1`, `::1`
//! (`[::1]` in a Host) and the names given with `rgs run --serve-host NAME`. A console bound
//! to every interface (`0.0.0.0`, `[::]`) also answers any IP address literal: the crew types
//! the boat computer's address, and a rebinding page can only ever send its own name, never
//! an address. Ports are not compared (a rebinding attack is told by its name), names are
//! compared without case and without a trailing dot. An HTTP/1.1 request without a Host (or
//! with two) is refused too; an HTTP/1.0 request without one is not a browser's.

use crate::ConsoleError;
use axum::extract::{Request, State};
use axum::http::{StatusCode, Version, header};
use axum::middleware::Next;
use axum::response::Response;
use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The names a server answers to (the console's, and `rgs review`'s page, which shares it):
/// its [`check`] middleware refuses every other Host with 421.
#[derive(Debug)]
pub struct AllowedHosts {
    names: Vec<String>,
    any_ip: bool,
    warned: AtomicBool,
    refused: prometheus_client::metrics::counter::Counter,
    /// How the user adds a name, for the refusal's message: `rgs run --serve-host NAME`.
    hint: &'static str,
}

impl AllowedHosts {
    /// The allow-list of a server bound to `bound`, with the extra names given; `hint` says
    /// how to add a name (`rgs run --serve-host NAME`).
    pub fn new(
        bound: SocketAddr,
        extra: &[String],
        hint: &'static str,
    ) -> Result<AllowedHosts, ConsoleError> {
        let mut names = vec![
            "localhost".to_string(),
            "127.0.0.1".to_string(),
            "::1".to_string(),
            bound.ip().to_string(),
        ];
        for e in extra {
            names.push(host_name(e)?);
        }
        names.sort();
        names.dedup();
        Ok(AllowedHosts {
            names,
            any_ip: bound.ip().is_unspecified(),
            warned: AtomicBool::new(false),
            refused: Default::default(),
            hint,
        })
    }

    /// Counts each refusal in `counter` (the console's `rgs_console_hosts_refused_total`).
    pub(crate) fn counted(mut self, counter: prometheus_client::metrics::counter::Counter) -> Self {
        self.refused = counter;
        self
    }

    /// Whether a request whose Host (or absolute-form authority) is `host` is answered.
    pub fn allows(&self, host: &str) -> bool {
        match split_host(host) {
            Some(name) => {
                (self.any_ip && name.parse::<IpAddr>().is_ok()) || self.names.contains(&name)
            }
            None => false,
        }
    }
}

/// `NAME` or `NAME:PORT` (a host name, an IPv4 address or a bracketed IPv6 address), as
/// `--serve-host` takes it: the name, normalised (lower case, no trailing dot).
pub fn host_name(given: &str) -> Result<String, ConsoleError> {
    split_host(given).ok_or_else(|| {
        ConsoleError::Host(format!(
            "`{}` is not a host name or address (like `boat.local`, `boat.local:8080`, `192.168.1.20` or `[fd00::20]`)",
            given.escape_debug()
        ))
    })
}

/// The host of `host[:port]`, normalised; `None` when it is not a name or an address.
fn split_host(s: &str) -> Option<String> {
    let (host, port) = if let Some(rest) = s.strip_prefix('[') {
        let (v6, after) = rest.split_once(']')?;
        v6.parse::<std::net::Ipv6Addr>().ok()?;
        let port = match after {
            "" => None,
            p => Some(p.strip_prefix(':')?),
        };
        (v6, port)
    } else {
        match s.rsplit_once(':') {
            Some((h, p)) => (h, Some(p)),
            None => (s, None),
        }
    };
    if let Some(p) = port
        && (p.is_empty() || p.len() > 5 || !p.bytes().all(|b| b.is_ascii_digit()))
    {
        return None;
    }
    let host = host.strip_suffix('.').unwrap_or(host).to_ascii_lowercase();
    let name_ok = !host.is_empty()
        && host.len() <= 253
        && host.split('.').all(|label| {
            !label.is_empty()
                && label.len() <= 63
                && !label.starts_with('-')
                && !label.ends_with('-')
                && label
                    .bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'-')
        });
    let v6 = s.starts_with('[');
    (v6 || name_ok).then_some(host)
}

/// The middleware: 421 for a Host not on the list, before any route runs.
pub async fn check(State(hosts): State<Arc<AllowedHosts>>, req: Request, next: Next) -> Response {
    let mut given = req.headers().get_all(header::HOST).iter();
    let (first, second) = (given.next(), given.next());
    let host = match (req.uri().authority(), first, second) {
        (Some(a), _, _) => Some(a.as_str().rsplit('@').next().unwrap_or("").to_string()),
        (None, Some(h), None) => h.to_str().ok().map(str::to_string),
        _ => None,
    };
    let allowed = match &host {
        Some(h) => hosts.allows(h),
        None => first.is_none() && req.version() <= Version::HTTP_10,
    };
    if allowed {
        return next.run(req).await;
    }
    hosts.refused.inc();
    if !hosts.warned.swap(true, Ordering::Relaxed) {
        tracing::warn!(
            host = host.as_deref().unwrap_or("(none)"),
            hint = hosts.hint,
            "a request for a host name this server does not answer to was refused (421); give the names its users type (counted in rgs_console_hosts_refused_total on the console, logged once)"
        );
    }
    crate::reply::error(
        StatusCode::MISDIRECTED_REQUEST,
        &format!(
            "this server does not answer to the host `{}`: open it by its address, localhost, or a name given with `{}`",
            host.as_deref().unwrap_or("").escape_debug(),
            hosts.hint
        ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_ports_and_addresses() {
        let h = AllowedHosts::new(
            "127.0.0.1:8080".parse().expect("addr"),
            &["Boat.Local".to_string(), "[fd00::20]:9".to_string()],
            "rgs run --serve-host NAME",
        )
        .expect("names");
        for ok in [
            "127.0.0.1:8080",
            "127.0.0.1",
            "localhost",
            "LOCALHOST:8080",
            "localhost.",
            "[::1]:8080",
            "[::1]",
            "boat.local:8080",
            "boat.local",
            "[fd00::20]",
        ] {
            assert!(h.allows(ok), "{ok}");
        }
        for bad in [
            "evil.example",
            "evil.example:8080",
            "localhost.evil.example",
            "127.0.0.2:8080",
            "192.168.1.20",
            "",
            ":8080",
            "boat.local:80x",
            "::1",
            "[::1]x",
            "boat.local@evil",
        ] {
            assert!(!h.allows(bad), "{bad}");
        }
        let any = AllowedHosts::new("0.0.0.0:8080".parse().expect("addr"), &[], "").expect("names");
        assert!(any.allows("192.168.1.20:8080") && any.allows("[fd00::20]:8080"));
        assert!(!any.allows("evil.example:8080"));
        assert!(host_name("boat_local").is_err() && host_name("boat.local:x").is_err());
        assert_eq!(
            host_name("Boat.Local.:8080").ok().as_deref(),
            Some("boat.local")
        );
    }
}
