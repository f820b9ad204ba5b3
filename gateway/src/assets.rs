//! What the gateway serves from its own binary: the console, the OpenAPI file, the map PNG.

use std::sync::Arc;

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use firefield_core::fire::Fire;
use firefield_core::grid::GridSpec;
use firefield_proto::msg::Grid;
use firefield_render::{MapLayers, default_px_per_cell, encode_png, render_map};
use nalgebra::Point2;

use crate::http::ApiError;
use crate::state::Robot;

/// The OpenAPI 3.1 description of the API.
pub(crate) const OPENAPI: &str = include_str!("../openapi.json");

const INDEX_HTML: &str = include_str!("../assets/index.html");
const CONSOLE_JS: &str = include_str!("../assets/console.js");
const CONSOLE_CSS: &str = include_str!("../assets/console.css");

/// The console may only talk to the gateway that served it.
const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; connect-src 'self'; img-src 'self' data: blob:; \
     style-src 'self'; script-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'";

fn asset(body: &'static str, content_type: &'static str) -> Response {
    let mut response = ([(header::CONTENT_TYPE, content_type)], body).into_response();
    let headers = response.headers_mut();
    headers.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CONTENT_SECURITY_POLICY),
    );
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    headers.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    response
}

pub(crate) async fn index() -> Response {
    asset(INDEX_HTML, "text/html; charset=utf-8")
}

pub(crate) async fn script() -> Response {
    asset(CONSOLE_JS, "text/javascript; charset=utf-8")
}

pub(crate) async fn style() -> Response {
    asset(CONSOLE_CSS, "text/css; charset=utf-8")
}

/// What the map picture is drawn from, copied out of the state so that the drawing runs
/// without holding it.
pub(crate) struct MapInputs {
    occupancy: Arc<Grid>,
    heat_flux: Option<Arc<Grid>>,
    fires: Vec<Fire>,
    q_danger_w_m2: f64,
    path: Vec<Point2<f64>>,
    goal: Option<Point2<f64>>,
    robot: Option<(f64, f64, f64)>,
}

impl MapInputs {
    pub fn of(robot: &Robot) -> Option<Self> {
        let occupancy = Arc::clone(&robot.occupancy.as_ref()?.value);
        let (fires, q_danger_w_m2) = robot.fires.as_ref().map_or_else(
            || (Vec::new(), firefield_core::fire::Q_DANGER_BASE_W_M2),
            |f| {
                let fires = f
                    .value
                    .fires
                    .iter()
                    .map(|f| Fire {
                        x_m: f.x_m,
                        y_m: f.y_m,
                        radius_m: f.radius_m,
                        power_w: f.power_w,
                        extent_m: None,
                    })
                    .collect();
                (fires, f.value.q_danger_w_m2)
            },
        );
        Some(Self {
            occupancy,
            heat_flux: robot.heat_flux.as_ref().map(|h| Arc::clone(&h.value)),
            fires,
            q_danger_w_m2,
            path: robot
                .path
                .as_ref()
                .map(|p| p.value.poses.iter().copied().map(Point2::from).collect())
                .unwrap_or_default(),
            goal: robot
                .goal
                .as_ref()
                .map(|g| Point2::new(g.value.x_m, g.value.y_m)),
            robot: robot
                .pose
                .as_ref()
                .map(|p| (p.value.x_m, p.value.y_m, p.value.yaw_rad)),
        })
    }

    /// The PNG.
    pub fn render(&self, robot_id: &str) -> Result<Vec<u8>, ApiError> {
        let failed = |what: &str, e: &dyn std::fmt::Display| {
            ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, format!("{what}: {e}"))
        };
        let g = &self.occupancy;
        let spec = GridSpec::new(
            g.width as usize,
            g.height as usize,
            g.resolution_m,
            g.origin_x_m,
            g.origin_y_m,
        )
        .map_err(|e| failed("the occupancy grid", &e))?;
        let occupancy = g
            .occupancy_f32(f32::NAN)
            .map_err(|e| failed("the occupancy grid", &e))?;
        let flux = self
            .heat_flux
            .as_ref()
            .filter(|h| h.spec() == g.spec())
            .and_then(|h| h.heat_flux_w_m2().ok());
        let title = format!("firefield: {robot_id}");
        let layers = MapLayers {
            heat_flux_w_m2: flux.as_deref(),
            fires: &self.fires,
            q_danger_w_m2: self.q_danger_w_m2,
            path: &self.path,
            start: self.path.first().copied(),
            goal: self.goal,
            robot: self.robot,
            title: Some(&title),
            ..MapLayers::new(spec, &occupancy)
        };
        let picture =
            render_map(&layers, default_px_per_cell(&spec)).map_err(|e| failed("drawing", &e))?;
        encode_png(&picture).map_err(|e| failed("PNG", &e))
    }
}
