//! The HTTP side: routes, authentication, limits and JSON errors.

use axum::Router;
use axum::extract::rejection::{JsonRejection, QueryRejection};
use axum::extract::{DefaultBodyLimit, FromRequest, FromRequestParts, Path, Query, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header, request::Parts};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{delete, get, post, put};
use serde::Deserialize;
use serde::de::DeserializeOwned;
use serde_json::{Value, json};

use crate::commands::{self, ConfigRequest, FireRequest, GoalRequest, Reply};
use crate::state;
use crate::tokens::Role;
use crate::{App, assets, ws};

/// Every route, `(method, path)`, as the OpenAPI file lists them.
pub const ROUTES: &[(&str, &str)] = &[
    ("GET", "/healthz"),
    ("GET", "/api/v1/openapi.json"),
    ("GET", "/api/v1/robots"),
    ("GET", "/api/v1/fleet"),
    ("GET", "/api/v1/robots/{id}/state"),
    ("GET", "/api/v1/robots/{id}/map.png"),
    ("POST", "/api/v1/robots/{id}/goal"),
    ("DELETE", "/api/v1/robots/{id}/goal"),
    ("PUT", "/api/v1/robots/{id}/config"),
    ("POST", "/api/v1/robots/{id}/fires"),
    ("DELETE", "/api/v1/robots/{id}/fires/{fire_id}"),
    ("POST", "/api/v1/robots/{id}/stop"),
    ("GET", "/api/v1/robots/{id}/stream"),
    ("GET", "/"),
    ("GET", "/console.js"),
    ("GET", "/console.css"),
];

/// A failure, answered as `{"error": message}`.
#[derive(Debug, Clone)]
pub(crate) struct ApiError {
    pub status: StatusCode,
    pub message: String,
}

impl ApiError {
    pub fn new(status: StatusCode, message: impl Into<String>) -> Self {
        Self {
            status,
            message: message.into(),
        }
    }

    pub fn body(&self) -> Value {
        json!({"error": self.message})
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut response = (self.status, axum::Json(self.body())).into_response();
        if self.status == StatusCode::UNAUTHORIZED {
            response.headers_mut().insert(
                header::WWW_AUTHENTICATE,
                HeaderValue::from_static("Bearer realm=\"firefield\""),
            );
        }
        response
    }
}

impl IntoResponse for Reply {
    fn into_response(self) -> Response {
        (self.status, axum::Json(self.body)).into_response()
    }
}

/// Who is asking, from their bearer token (everyone is an operator without `--tokens`).
#[derive(Debug, Clone)]
pub(crate) struct Caller {
    pub name: String,
    pub role: Role,
}

impl Caller {
    pub fn require_operator(&self) -> Result<(), ApiError> {
        if self.role == Role::Operator {
            Ok(())
        } else {
            Err(ApiError::new(
                StatusCode::FORBIDDEN,
                format!(
                    "token {:?} is a viewer: only operators may command the robot",
                    self.name
                ),
            ))
        }
    }
}

/// The token of a request: `Authorization: Bearer T`, or `?access_token=T` on the stream
/// (browsers cannot set headers on a WebSocket).
fn presented_token(parts: &Parts) -> Result<Option<String>, ApiError> {
    if let Some(value) = parts.headers.get(header::AUTHORIZATION) {
        let text = value.to_str().unwrap_or("");
        let token = text
            .strip_prefix("Bearer ")
            .or_else(|| text.strip_prefix("bearer "))
            .ok_or_else(|| {
                ApiError::new(
                    StatusCode::UNAUTHORIZED,
                    "the Authorization header must be `Bearer TOKEN`",
                )
            })?;
        return Ok(Some(token.trim().to_owned()));
    }
    if parts.uri.path().ends_with("/stream") {
        let query = parts.uri.query().unwrap_or("");
        for pair in query.split('&') {
            if let Some(token) = pair.strip_prefix("access_token=") {
                return Ok(Some(percent_decode(token)));
            }
        }
    }
    Ok(None)
}

/// Decodes `%XX` and `+` of a query value (tokens are URL-safe, but a client may escape).
fn percent_decode(s: &str) -> String {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while let Some(&b) = bytes.get(i) {
        if b == b'%' {
            let decoded = bytes
                .get(i + 1..i + 3)
                .and_then(|hex| std::str::from_utf8(hex).ok())
                .and_then(|hex| u8::from_str_radix(hex, 16).ok());
            if let Some(d) = decoded {
                out.push(d);
                i += 3;
                continue;
            }
        }
        out.push(if b == b'+' { b' ' } else { b });
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

impl FromRequestParts<App> for Caller {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, app: &App) -> Result<Self, Self::Rejection> {
        let Some(tokens) = &app.options.tokens else {
            return Ok(Self {
                name: "anonymous".to_owned(),
                role: Role::Operator,
            });
        };
        let token = presented_token(parts)?.ok_or_else(|| {
            ApiError::new(
                StatusCode::UNAUTHORIZED,
                "this gateway needs a token: send `Authorization: Bearer TOKEN`",
            )
        })?;
        let holder = tokens
            .verify(&token)
            .ok_or_else(|| ApiError::new(StatusCode::UNAUTHORIZED, "unknown token"))?;
        Ok(Self {
            name: holder.name,
            role: holder.role,
        })
    }
}

/// Path parameters whose every rejection (bad percent-encoding, invalid UTF-8) is a JSON
/// error.
pub(crate) struct Params<T>(pub T);

impl<T: DeserializeOwned + Send> FromRequestParts<App> for Params<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, app: &App) -> Result<Self, Self::Rejection> {
        match Path::<T>::from_request_parts(parts, app).await {
            Ok(Path(v)) => Ok(Self(v)),
            Err(rejection) => Err(ApiError::new(
                StatusCode::BAD_REQUEST,
                format!("bad path: {}", rejection.body_text()),
            )),
        }
    }
}

/// A JSON body whose every rejection (bad JSON, wrong type, too large, no content type) is a
/// JSON error.
pub(crate) struct Body<T>(pub T);

impl<T: DeserializeOwned + Send> FromRequest<App> for Body<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, app: &App) -> Result<Self, Self::Rejection> {
        match axum::Json::<T>::from_request(req, app).await {
            Ok(axum::Json(v)) => Ok(Self(v)),
            Err(rejection) => Err(json_rejection(&rejection)),
        }
    }
}

fn json_rejection(rejection: &JsonRejection) -> ApiError {
    let status = rejection.status();
    let message = match status {
        StatusCode::PAYLOAD_TOO_LARGE => "the request body is too large".to_owned(),
        StatusCode::UNSUPPORTED_MEDIA_TYPE => {
            "send the body as JSON with `Content-Type: application/json`".to_owned()
        }
        _ => format!("bad JSON body: {}", rejection.body_text()),
    };
    // A body that is valid JSON of the wrong shape is unprocessable, like a refused goal.
    ApiError::new(status, message)
}

fn query_rejection(rejection: &QueryRejection) -> ApiError {
    ApiError::new(
        StatusCode::BAD_REQUEST,
        format!("bad query: {}", rejection.body_text()),
    )
}

/// Builds the router over `app`.
pub(crate) fn router(app: App) -> Router {
    let limit = app.options.body_limit_bytes;
    Router::new()
        .route("/healthz", get(healthz))
        .route("/api/v1/openapi.json", get(openapi))
        .route("/api/v1/robots", get(robots))
        .route("/api/v1/fleet", get(fleet))
        .route("/api/v1/robots/{id}/state", get(robot_state))
        .route("/api/v1/robots/{id}/map.png", get(map_png))
        .route(
            "/api/v1/robots/{id}/goal",
            post(send_goal).delete(cancel_goal),
        )
        .route("/api/v1/robots/{id}/config", put(set_config))
        .route("/api/v1/robots/{id}/fires", post(add_fire))
        .route("/api/v1/robots/{id}/fires/{fire_id}", delete(clear_fire))
        .route("/api/v1/robots/{id}/stop", post(stop))
        .route("/api/v1/robots/{id}/stream", get(ws::upgrade))
        .route("/", get(assets::index))
        .route("/console.js", get(assets::script))
        .route("/console.css", get(assets::style))
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(DefaultBodyLimit::max(limit))
        .layer(middleware::from_fn_with_state(app.clone(), guard))
        .with_state(app)
}

/// Every request: a time limit, and headers that keep browsers strict.
async fn guard(State(app): State<App>, req: Request, next: Next) -> Response {
    let timeout = app.options.request_timeout;
    let mut response = match tokio::time::timeout(timeout, next.run(req)).await {
        Ok(response) => response,
        Err(_) => ApiError::new(
            StatusCode::REQUEST_TIMEOUT,
            format!("the request took longer than {} s", timeout.as_secs_f64()),
        )
        .into_response(),
    };
    let headers = response.headers_mut();
    headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    headers
        .entry(header::CACHE_CONTROL)
        .or_insert(HeaderValue::from_static("no-store"));
    response
}

async fn not_found(req: Request) -> ApiError {
    ApiError::new(
        StatusCode::NOT_FOUND,
        format!("no route {} (see /api/v1/openapi.json)", req.uri().path()),
    )
}

async fn method_not_allowed(req: Request) -> ApiError {
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        format!("{} is not allowed on {}", req.method(), req.uri().path()),
    )
}

async fn healthz(State(app): State<App>) -> axum::Json<Value> {
    let robots: serde_json::Map<String, Value> = app
        .fleet
        .read_all(|id, r| (id.to_owned(), state::services_view(r)))
        .into_iter()
        .collect();
    axum::Json(json!({"status": "ok", "robots": robots}))
}

async fn openapi() -> Response {
    (
        [(header::CONTENT_TYPE, "application/json")],
        assets::OPENAPI,
    )
        .into_response()
}

async fn robots(State(app): State<App>, caller: Caller) -> axum::Json<Value> {
    let _ = caller;
    let robots = app.fleet.read_all(|id, r| {
        json!({
            "robot_id": id,
            "services": state::services_view(r),
            "age_s": r.last_seen.map(|t| t.elapsed().as_secs_f64()),
        })
    });
    axum::Json(json!({"robots": robots}))
}

async fn fleet(State(app): State<App>, caller: Caller) -> axum::Json<Value> {
    let _ = caller;
    axum::Json(app.fleet.fleet_view())
}

async fn robot_state(
    State(app): State<App>,
    caller: Caller,
    Params(id): Params<String>,
) -> Result<axum::Json<Value>, ApiError> {
    let _ = caller;
    let robot = commands::known_robot(&app, &id)?;
    app.fleet
        .read(robot.as_str(), |r| state::state_view(robot.as_str(), r))
        .map(axum::Json)
        .ok_or_else(|| ApiError::new(StatusCode::NOT_FOUND, format!("no robot {id:?}")))
}

async fn map_png(
    State(app): State<App>,
    caller: Caller,
    Params(id): Params<String>,
) -> Result<Response, ApiError> {
    let _ = caller;
    let robot = commands::known_robot(&app, &id)?;
    let layers = app
        .fleet
        .read(robot.as_str(), assets::MapInputs::of)
        .flatten()
        .ok_or_else(|| {
            ApiError::new(
                StatusCode::NOT_FOUND,
                format!("no map of robot {id:?} yet: the field service has not published field/occupancy"),
            )
        })?;
    let png = tokio::task::spawn_blocking(move || layers.render(robot.as_str()))
        .await
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))??;
    Ok(([(header::CONTENT_TYPE, "image/png")], png).into_response())
}

async fn send_goal(
    State(app): State<App>,
    caller: Caller,
    Params(id): Params<String>,
    Body(req): Body<GoalRequest>,
) -> Result<Reply, ApiError> {
    commands::goal(&app, &id, &caller, &req).await
}

async fn cancel_goal(
    State(app): State<App>,
    caller: Caller,
    Params(id): Params<String>,
) -> Result<Reply, ApiError> {
    commands::cancel(&app, &id, &caller).await
}

async fn set_config(
    State(app): State<App>,
    caller: Caller,
    Params(id): Params<String>,
    Body(req): Body<ConfigRequest>,
) -> Result<Reply, ApiError> {
    commands::config(&app, &id, &caller, &req).await
}

async fn add_fire(
    State(app): State<App>,
    caller: Caller,
    Params(id): Params<String>,
    Body(req): Body<FireRequest>,
) -> Result<Reply, ApiError> {
    commands::add_fire(&app, &id, &caller, &req).await
}

async fn clear_fire(
    State(app): State<App>,
    caller: Caller,
    Params((id, fire_id)): Params<(String, String)>,
) -> Result<Reply, ApiError> {
    commands::clear_fire(&app, &id, &caller, &fire_id).await
}

async fn stop(
    State(app): State<App>,
    caller: Caller,
    Params(id): Params<String>,
) -> Result<Reply, ApiError> {
    commands::stop(&app, &id, &caller).await
}

/// `?grid_hz=` of the stream.
#[derive(Debug, Deserialize)]
pub(crate) struct StreamQuery {
    pub grid_hz: Option<f64>,
    /// `true`: after the first grid, changes go as `grid_update` windows.
    pub grid_updates: Option<bool>,
    #[allow(dead_code)] // read from the raw query by the authentication
    pub access_token: Option<String>,
}

/// The stream's query, with a JSON error when it does not parse.
pub(crate) fn stream_query(
    query: Result<Query<StreamQuery>, QueryRejection>,
) -> Result<StreamQuery, ApiError> {
    query.map(|Query(q)| q).map_err(|e| query_rejection(&e))
}

/// The `Host` of a request, for the WebSocket origin check.
pub(crate) fn host(headers: &HeaderMap) -> Option<&str> {
    headers.get(header::HOST).and_then(|h| h.to_str().ok())
}

#[cfg(test)]
mod tests {
    use super::percent_decode;

    #[test]
    fn query_values_are_percent_decoded() {
        assert_eq!(percent_decode("ff_abc-_"), "ff_abc-_");
        assert_eq!(percent_decode("a%2Bb+c"), "a+b c");
        assert_eq!(percent_decode("50%"), "50%");
        assert_eq!(percent_decode("%zz"), "%zz");
        assert_eq!(percent_decode("%4"), "%4");
    }
}
