//! The `[http]` table of `server.toml` and the admin token it names.

use super::*;

/// The shortest admin token accepted: a short token is guessed (the routes answer 401 at any
/// rate).
pub const MIN_ADMIN_TOKEN_BYTES: usize = 16;

/// The `[http]` table of `server.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HttpConfig {
    /// Listen address (`host:port`).
    pub bind: String,
    /// Largest request body accepted (bytes); larger ones get 413.
    pub body_limit_bytes: usize,
    /// Time limit of a request (ms); slower ones get 408. Not applied to the event stream.
    pub request_timeout_ms: u64,
    /// File holding the admin bearer token (whitespace trimmed).
    pub admin_token_file: Option<PathBuf>,
    /// Environment variable holding the admin bearer token; it wins over the file.
    pub admin_token_env: String,
    /// `nice` level of the threads that answer HTTP (the tokio runtime of `server serve`; the
    /// ingest runs on Zenoh's threads and the core's own), from -20 to 19; 0 (the default)
    /// leaves them as started. Below 0 the API stays responsive while ingest saturates the
    /// CPUs; it needs root or `CAP_SYS_NICE` (else a warning, and the level stays 0).
    pub thread_nice: i32,
    /// Most connections held open at once; further ones wait in the kernel's accept queue.
    pub max_connections: usize,
    /// Most requests in flight at once (health and metrics apart); further ones get 503 with
    /// `Retry-After`.
    pub max_concurrent_requests: usize,
    /// Most event streams (`/api/v1/events`) open at once; further ones get 503.
    pub max_event_streams: usize,
    /// Origins whose browser pages may read the API (CORS), e.g. the mapping team's tool at
    /// `http://10.0.0.5:3000`; `"*"` for any; empty (the default): no CORS headers, so only
    /// pages served by the server itself read it.
    pub cors_origins: Vec<String>,
    /// Where the map is on Earth, for `/api/v1/objects.geojson`.
    pub geojson: GeoJsonConfig,
}

/// `[http.geojson]`: the map frame's place on Earth. With an origin, GeoJSON coordinates are
/// WGS 84 longitude and latitude (RFC 7946), from a local tangent plane at the origin (exact
/// to a millimetre over an arena); without, they are the map's own metres (x, y), which web-map
/// tools read in a plain Cartesian frame (Leaflet's `CRS.Simple`, QGIS without a CRS).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GeoJsonConfig {
    /// Latitude of the map's origin (degrees, WGS 84).
    pub origin_lat_deg: Option<f64>,
    /// Longitude of the map's origin (degrees, WGS 84).
    pub origin_lon_deg: Option<f64>,
    /// Heading of the map's x axis, counter-clockwise from east (degrees).
    pub map_yaw_deg: f64,
}

impl Default for HttpConfig {
    fn default() -> Self {
        Self {
            bind: "127.0.0.1:8080".to_owned(),
            body_limit_bytes: 64 * 1024,
            request_timeout_ms: 10_000,
            admin_token_file: None,
            admin_token_env: DEFAULT_ADMIN_TOKEN_ENV.to_owned(),
            thread_nice: 0,
            max_connections: 512,
            max_concurrent_requests: 64,
            max_event_streams: 32,
            cors_origins: Vec::new(),
            geojson: GeoJsonConfig::default(),
        }
    }
}

impl HttpConfig {
    /// The admin token: from the environment variable `admin_token_env` if it is set, else from
    /// `admin_token_file` if configured, else none (the admin routes then answer 503).
    /// Surrounding whitespace is trimmed; an empty token, an unreadable file or a non-UTF-8
    /// value is an error.
    pub fn load_token(&self) -> Result<Option<String>, String> {
        self.load_token_with(|name| std::env::var_os(name))
    }

    pub(super) fn load_token_with(
        &self,
        env: impl Fn(&str) -> Option<std::ffi::OsString>,
    ) -> Result<Option<String>, String> {
        let check = |token: &str, from: &str| {
            let token = token.trim();
            if token.len() < MIN_ADMIN_TOKEN_BYTES {
                Err(format!(
                    "admin token from {from} is {} bytes: at least {MIN_ADMIN_TOKEN_BYTES} \
                     (e.g. `openssl rand -hex 16`)",
                    token.len()
                ))
            } else {
                Ok(Some(token.to_owned()))
            }
        };
        if !self.admin_token_env.is_empty()
            && let Some(value) = env(&self.admin_token_env)
        {
            let from = format!("environment variable {}", self.admin_token_env);
            let value = value
                .into_string()
                .map_err(|_| format!("admin token from {from} is not UTF-8"))?;
            return check(&value, &from);
        }
        match &self.admin_token_file {
            None => Ok(None),
            Some(path) => {
                let from = format!("file {}", path.display());
                let value = std::fs::read_to_string(path)
                    .map_err(|e| format!("cannot read admin token {from}: {e}"))?;
                check(&value, &from)
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Bodies
