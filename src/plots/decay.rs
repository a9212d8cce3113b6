//! What GRU-D-style models learned about missing data: input decay gamma_x and hidden
//! decay against hours since each variable was last observed, one small panel per
//! variable, models side by side in colour (solid: input, dashed: hidden). Variables
//! are ordered from the most decaying (lowest mean gamma_x of the first model over the
//! hours drawn) to the least; with many variables the 12 most and 12 least are shown.

use anyhow::Result;
use plotters::prelude::*;

use super::decay_source::DecayCurves;
use super::{colour, plot_error, svg_string, FONT};

/// How many of the most and of the least decaying variables are drawn.
pub const SHOWN_EACH: usize = 12;

const COLUMNS: usize = 6;
const CELL_WIDTH: u32 = 230;
const CELL_HEIGHT: u32 = 170;

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Variable indices of `curves` from the most to the least decaying, keeping the
/// `each` most and `each` least when there are more than `2 * each`.
pub fn decay_order(curves: &DecayCurves, each: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..curves.channels.len()).collect();
    order.sort_by(|&a, &b| mean(&curves.input[a]).total_cmp(&mean(&curves.input[b])));
    if order.len() > 2 * each {
        let tail = order.split_off(order.len() - each);
        order.truncate(each);
        order.extend(tail);
    }
    order
}

/// The decay picture of `models` (the first one orders the variables).
pub fn decay_svg(title: &str, models: &[DecayCurves]) -> Result<String> {
    let Some(first) = models.first() else {
        anyhow::bail!("no model with learned decays to draw");
    };
    let order = decay_order(first, SHOWN_EACH);
    let names: Vec<&str> = order.iter().map(|&i| first.channels[i].as_str()).collect();
    let rows = names.len().div_ceil(COLUMNS).max(1);
    let header = 56;
    svg_string(COLUMNS as u32 * CELL_WIDTH, header + rows as u32 * CELL_HEIGHT, |root| {
        root.draw(&Text::new(title.to_string(), (10, 6), (FONT, 15).into_font().style(FontStyle::Bold))).map_err(plot_error)?;
        let shown = if order.len() < first.channels.len() {
            format!("the {SHOWN_EACH} most and {SHOWN_EACH} least decaying of {} variables", first.channels.len())
        } else {
            format!("all {} variables", first.channels.len())
        };
        let note = format!("{shown}, most decaying first; solid: input decay γx, dashed: hidden decay (mean over units); x: hours since last observed");
        root.draw(&Text::new(note, (10, 26), (FONT, 11))).map_err(plot_error)?;
        let mut x = 10;
        for (m, curves) in models.iter().enumerate() {
            let c = colour(m);
            root.draw(&PathElement::new(vec![(x, 46), (x + 22, 46)], c.stroke_width(3))).map_err(plot_error)?;
            root.draw(&Text::new(curves.model.clone(), (x + 26, 40), (FONT, 12))).map_err(plot_error)?;
            x += 40 + 8 * curves.model.len() as i32;
        }
        let body = root.margin(header, 0, 0, 0);
        let cells = body.split_evenly((rows, COLUMNS));
        let max_hours = first.hours.last().copied().unwrap_or(48.0).max(1.0);
        for (cell, name) in cells.iter().zip(&names) {
            let mut chart = ChartBuilder::on(cell)
                .caption(*name, (FONT, 12))
                .margin(4)
                .x_label_area_size(18)
                .y_label_area_size(28)
                .build_cartesian_2d(0f64..max_hours, 0f64..1.02f64)
                .map_err(plot_error)?;
            chart.configure_mesh().x_labels(4).y_labels(3).label_style((FONT, 9)).draw().map_err(plot_error)?;
            for (m, curves) in models.iter().enumerate() {
                let Some(d) = curves.channels.iter().position(|c| c == name) else { continue };
                let c = colour(m);
                let input: Vec<(f64, f64)> = curves.hours.iter().copied().zip(curves.input[d].iter().copied()).collect();
                let hidden: Vec<(f64, f64)> = curves.hours.iter().copied().zip(curves.hidden[d].iter().copied()).collect();
                chart.draw_series(LineSeries::new(input, c.stroke_width(2))).map_err(plot_error)?;
                chart.draw_series(DashedLineSeries::new(hidden, 5, 3, c.stroke_width(1))).map_err(plot_error)?;
            }
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curves(model: &str, rates: &[f64]) -> DecayCurves {
        let hours: Vec<f64> = (0..=48).map(|h| h as f64).collect();
        let decay = |r: f64| hours.iter().map(|h| (-r * h).exp()).collect::<Vec<_>>();
        DecayCurves {
            model: model.into(),
            channels: (0..rates.len()).map(|i| format!("V{i}")).collect(),
            input: rates.iter().map(|&r| decay(r)).collect(),
            hidden: rates.iter().map(|&r| decay(r / 2.0)).collect(),
            hours,
        }
    }

    #[test]
    fn variables_are_ordered_most_decaying_first_and_trimmed() {
        let rates: Vec<f64> = (0..30).map(|i| ((i * 7) % 30) as f64 / 10.0).collect();
        let c = curves("grud", &rates);
        let order = decay_order(&c, 12);
        assert_eq!(order.len(), 24);
        let r: Vec<f64> = order.iter().map(|&i| rates[i]).collect();
        assert!(r.windows(2).all(|w| w[0] >= w[1]), "fastest decay first: {r:?}");
        assert_eq!(r[0], 2.9);
        assert_eq!(*r.last().unwrap(), 0.0);
        assert_eq!(decay_order(&curves("grud", &[0.1, 0.5]), 12), vec![1, 0]);
    }

    #[test]
    fn both_models_are_drawn_in_every_panel() {
        let svg = decay_svg("decays · mortality · fold 0 · seed 0", &[curves("grud", &[0.1, 0.5, 1.0]), curves("ext_ode_grud", &[0.2, 0.4, 0.9])]).unwrap();
        for name in ["V0", "V1", "V2", "grud", "ext_ode_grud", "all 3 variables"] {
            assert!(svg.contains(name), "{name}");
        }
        assert!(decay_svg("none", &[]).is_err());
    }
}
