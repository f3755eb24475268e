//! The order the page shows frame sets in: survey time, or those that teach the model most
//! first (active learning's uncertainty sampling): the decision score nearest α, or the
//! highest mean patch entropy.

use crate::survey::Item;
use serde::Serialize;

/// α of a decision that names none (the score is read as a probability).
pub const DEFAULT_ALPHA: f64 = 0.5;

/// How to order the frame sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Order {
    /// Survey order (seq).
    #[default]
    Time,
    /// |score - α| ascending: the decisions nearest their threshold first.
    Uncertainty,
    /// Mean patch entropy descending: the frames the model is least sure of first.
    Entropy,
}

impl Order {
    /// Its name, as `--order` takes it.
    pub fn as_str(self) -> &'static str {
        match self {
            Order::Time => "time",
            Order::Uncertainty => "uncertainty",
            Order::Entropy => "entropy",
        }
    }
}

/// What an item is ordered by, for the page to show (`|score - α|` or the entropy).
pub fn key(order: Order, item: &Item) -> Option<f64> {
    match order {
        Order::Time => None,
        Order::Uncertainty => {
            Some((f64::from(item.score) - item.alpha.unwrap_or(DEFAULT_ALPHA)).abs())
        }
        Order::Entropy => item.entropy,
    }
}

/// The items' indices in `order`; ties (and items without an entropy, last) in survey order.
pub fn arrange(items: &[Item], order: Order) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..items.len()).collect();
    match order {
        Order::Time => idx.sort_by_key(|&i| items[i].seq),
        Order::Uncertainty => idx.sort_by(|&a, &b| {
            let (ka, kb) = (key(order, &items[a]), key(order, &items[b]));
            ka.unwrap_or(f64::INFINITY)
                .total_cmp(&kb.unwrap_or(f64::INFINITY))
                .then(items[a].seq.cmp(&items[b].seq))
        }),
        Order::Entropy => idx.sort_by(|&a, &b| {
            let (ka, kb) = (key(order, &items[a]), key(order, &items[b]));
            kb.unwrap_or(f64::NEG_INFINITY)
                .total_cmp(&ka.unwrap_or(f64::NEG_INFINITY))
                .then(items[a].seq.cmp(&items[b].seq))
        }),
    }
    idx
}

#[cfg(test)]
mod tests {
    use super::*;

    fn item(seq: u64, score: f32, entropy: Option<f64>) -> Item {
        Item {
            seq,
            timestamp_ms: None,
            deploy: f64::from(score) > 0.3,
            score,
            reason: String::new(),
            fail_safe: false,
            alpha: Some(0.3),
            entropy,
            cameras: Vec::new(),
        }
    }

    #[test]
    fn orders() {
        let items = [
            item(0, 0.9, Some(0.1)),
            item(1, 0.35, Some(0.8)),
            item(2, 0.25, None),
            item(3, 0.0, Some(0.8)),
        ];
        assert_eq!(arrange(&items, Order::Time), [0, 1, 2, 3]);
        // |0.9-0.3| = 0.6, 0.05, 0.05, 0.3: ties by seq
        assert_eq!(arrange(&items, Order::Uncertainty), [1, 2, 3, 0]);
        assert_eq!(arrange(&items, Order::Entropy), [1, 3, 0, 2]);
    }
}
