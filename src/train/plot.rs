//! Training curves as an SVG picture.
