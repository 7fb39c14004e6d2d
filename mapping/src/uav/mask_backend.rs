//! A [`Segmenter`] backend that returns masks it was given instead of running a network: for
//! evaluation on ground-truth masks and for simulation. The caller reads them (files, a bag
//! topic) and queues them here.
//!
//! Masks are grey images (encoded PNG or TIFF, or a `sensor_msgs/Image` mono8/mono16). [`MaskEncoding`] says how grey values become classes.
//! Each [`Segmenter::segment`] call returns the next queued mask, which must have the
//! image's size.

use std::collections::VecDeque;

use bags::{Image, Pixels};
use models::{LabelMap, ModelError, RgbImage, Segmenter};

use super::geotiff::{GeoImage, GeoPixels};
use super::{Result, bad};

/// How grey values of a mask map to class indices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MaskEncoding {
    /// 0 is class 0 (background); any other value is `class`.
    Binary {
        /// The class index of non-zero pixels.
        class: u16,
    },
    /// The value is the class index.
    ClassIndex,
}

/// Masks from files or a bag topic behind the segmenter trait.
#[derive(Debug, Clone)]
pub struct MaskSegmenter {
    classes: Vec<String>,
    queue: VecDeque<(String, LabelMap)>,
    served: usize,
}

impl MaskSegmenter {
    /// A backend with these class names (index 0 is usually `background`) and no masks.
    pub fn new(classes: Vec<String>) -> Result<Self> {
        if classes.is_empty() {
            return Err(bad("mask backend", "no class names given"));
        }
        Ok(MaskSegmenter {
            classes,
            queue: VecDeque::new(),
            served: 0,
        })
    }

    /// Queues a label map; `what` names it in later errors. Class indices must be known.
    pub fn push(&mut self, what: impl Into<String>, mut labels: LabelMap) -> Result<()> {
        let what = what.into();
        if labels.labels.len() != labels.width as usize * labels.height as usize {
            return Err(bad(
                &what,
                format!(
                    "{} labels for {}×{} pixels",
                    labels.labels.len(),
                    labels.width,
                    labels.height
                ),
            ));
        }
        if let Some(&l) = labels
            .labels
            .iter()
            .find(|&&l| l as usize >= self.classes.len())
        {
            return Err(bad(
                &what,
                format!(
                    "class index {l} but only {} classes ({:?})",
                    self.classes.len(),
                    self.classes
                ),
            ));
        }
        labels.classes = self.classes.clone();
        self.queue.push_back((what, labels));
        Ok(())
    }

    /// Masks not yet returned.
    pub fn remaining(&self) -> usize {
        self.queue.len()
    }

    /// Queues an encoded mask (PNG or TIFF, one grey band, detected by content).
    pub fn push_encoded(
        &mut self,
        what: impl Into<String>,
        bytes: &[u8],
        encoding: MaskEncoding,
    ) -> Result<()> {
        let what = what.into();
        let labels = decode_mask(bytes, &what, encoding)?;
        self.push(what, labels)
    }

    /// Queues a mask carried as a ROS image (`mono8`, `mono16` or `8UC1`).
    pub fn push_image(
        &mut self,
        what: impl Into<String>,
        msg: &Image,
        encoding: MaskEncoding,
    ) -> Result<()> {
        let what = what.into();
        let img = msg.decode().map_err(|e| bad(&what, e.to_string()))?;
        let values: Vec<u16> = match img.pixels {
            Pixels::Mono8(v) => v.into_iter().map(u16::from).collect(),
            Pixels::Mono16(v) => v,
            _ => {
                return Err(bad(
                    &what,
                    format!("encoding {:?} is not a grey mask", msg.encoding),
                ));
            }
        };
        let labels = labels_from_values(&what, img.width, img.height, &values, encoding)?;
        self.push(what, labels)
    }
}

/// Decodes a grey mask (TIFF or PNG, by content) into a label map.
pub fn decode_mask(bytes: &[u8], what: &str, encoding: MaskEncoding) -> Result<LabelMap> {
    if bytes.starts_with(b"II*\0") || bytes.starts_with(b"MM\0*") {
        let img = GeoImage::decode(bytes, what)?;
        let values: Vec<u16> = match img.pixels {
            GeoPixels::U8(v) => v.into_iter().map(u16::from).collect(),
            GeoPixels::U16(v) => v,
        };
        return labels_from_values(what, img.width, img.height, &values, encoding);
    }
    let img = image::load_from_memory(bytes)
        .map_err(|e| bad(what, format!("not a readable PNG/TIFF mask: {e}")))?;
    let (w, h) = (img.width(), img.height());
    let values: Vec<u16> = match img {
        image::DynamicImage::ImageLuma16(g) => g.into_raw(),
        other => other
            .to_luma8()
            .into_raw()
            .into_iter()
            .map(u16::from)
            .collect(),
    };
    labels_from_values(what, w, h, &values, encoding)
}

/// Grey values → label map by `encoding` (class names are filled in by [`MaskSegmenter::push`]).
pub fn labels_from_values(
    what: &str,
    width: u32,
    height: u32,
    values: &[u16],
    encoding: MaskEncoding,
) -> Result<LabelMap> {
    if width == 0 || height == 0 {
        return Err(bad(what, format!("mask is {width}×{height} pixels")));
    }
    if values.len() != width as usize * height as usize {
        return Err(bad(
            what,
            format!("{} values for {width}×{height} pixels", values.len()),
        ));
    }
    let labels = match encoding {
        MaskEncoding::Binary { class } => values
            .iter()
            .map(|&v| if v == 0 { 0 } else { class })
            .collect(),
        MaskEncoding::ClassIndex => values.to_vec(),
    };
    Ok(LabelMap {
        width,
        height,
        labels,
        classes: Vec::new(),
    })
}

impl Segmenter for MaskSegmenter {
    fn classes(&self) -> &[String] {
        &self.classes
    }

    fn segment(&mut self, image: &RgbImage) -> models::Result<LabelMap> {
        let index = self.served;
        let (what, labels) = self.queue.pop_front().ok_or_else(|| {
            ModelError::InvalidInput(format!(
                "mask backend: no mask left for image {index} ({index} masks were given)"
            ))
        })?;
        self.served += 1;
        if labels.width != image.width() || labels.height != image.height() {
            return Err(ModelError::BadImage {
                what: format!("mask {index} ({what})"),
                message: format!(
                    "mask is {}×{} pixels but the image is {}×{}",
                    labels.width,
                    labels.height,
                    image.width(),
                    image.height()
                ),
            });
        }
        Ok(labels)
    }
}
