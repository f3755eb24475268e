//! What people look at after a survey: the GeoJSON track of every decision ([`geo`]), the
//! same as KML ([`kml`]), and
//! the offline HTML report with its plots ([`report`]), made from the decision records
//! (`rgs-log`). Each frame's patch overlay is `rgs-overlay`'s (the live console draws it too).

pub mod geo;
pub mod kml;
pub mod report;
