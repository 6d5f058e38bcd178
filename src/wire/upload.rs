//! The hand-written `Deserialize` of [`MapUpload`]: an upload body is read key by key
//! straight into typed fields (serde's derive for a flattened, internally tagged enum would
//! first buffer the whole body as a tree of `Content` values), and an unknown key, a key
//! given twice or a key of another format is refused, naming it.

use serde::de::{MapAccess, Visitor};
use serde::{Deserialize, Deserializer};

use super::maps::{MapSource, MapUpload};
use crate::map::GridSpec;

/// The keys of an upload body.
enum UploadKey {
    Name,
    Format,
    Yaml,
    Image,
    Text,
    Resolution,
    Grid,
}

/// Every key an upload body may have, whatever its format.
const UPLOAD_KEYS: &[&str] = &["name", "format", "yaml", "image", "text", "resolution", "grid"];

impl<'de> Deserialize<'de> for UploadKey {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct KeyVisitor;
        impl Visitor<'_> for KeyVisitor {
            type Value = UploadKey;

            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a key of a map upload")
            }

            fn visit_str<E: serde::de::Error>(self, key: &str) -> Result<UploadKey, E> {
                Ok(match key {
                    "name" => UploadKey::Name,
                    "format" => UploadKey::Format,
                    "yaml" => UploadKey::Yaml,
                    "image" => UploadKey::Image,
                    "text" => UploadKey::Text,
                    "resolution" => UploadKey::Resolution,
                    "grid" => UploadKey::Grid,
                    _ => return Err(E::unknown_field(key, UPLOAD_KEYS)),
                })
            }
        }
        deserializer.deserialize_identifier(KeyVisitor)
    }
}

/// The value of `format`.
#[derive(Deserialize)]
#[serde(rename_all = "lowercase")]
enum UploadFormat {
    Ros,
    Movingai,
    Grid,
}

/// The fields of an upload body, gathered in whatever order they come.
#[derive(Default)]
struct UploadFields {
    name: Option<String>,
    format: Option<UploadFormat>,
    yaml: Option<String>,
    image: Option<String>,
    text: Option<String>,
    resolution: Option<Option<f64>>,
    grid: Option<GridSpec>,
}

/// Stores a field's value, refusing a second one.
fn set_once<T, E: serde::de::Error>(slot: &mut Option<T>, key: &'static str, value: T) -> Result<(), E> {
    if slot.is_some() {
        return Err(E::duplicate_field(key));
    }
    *slot = Some(value);
    Ok(())
}

impl UploadFields {
    /// The upload, once every field the format requires is present and none of another
    /// format's is.
    fn finish<E: serde::de::Error>(self) -> Result<MapUpload, E> {
        let need = |value: Option<String>, key: &'static str| value.ok_or_else(|| E::missing_field(key));
        let name = need(self.name, "name")?;
        let format = self.format.ok_or_else(|| E::missing_field("format"))?;
        let (format_name, own): (&str, &[&str]) = match format {
            UploadFormat::Ros => ("ros", &["yaml", "image"]),
            UploadFormat::Movingai => ("movingai", &["text", "resolution"]),
            UploadFormat::Grid => ("grid", &["grid"]),
        };
        let present = [
            ("yaml", self.yaml.is_some()),
            ("image", self.image.is_some()),
            ("text", self.text.is_some()),
            ("resolution", self.resolution.is_some()),
            ("grid", self.grid.is_some()),
        ];
        if let Some((key, _)) = present.iter().find(|(key, there)| *there && !own.contains(key)) {
            return Err(E::custom(format_args!(
                "field `{key}` does not belong to format `{format_name}`, whose fields are `name`, `format`, {}",
                own.iter().map(|k| format!("`{k}`")).collect::<Vec<_>>().join(", ")
            )));
        }
        let source = match format {
            UploadFormat::Ros => {
                MapSource::Ros { yaml: need(self.yaml, "yaml")?, image: need(self.image, "image")? }
            }
            UploadFormat::Movingai => {
                MapSource::Movingai { text: need(self.text, "text")?, resolution: self.resolution.flatten() }
            }
            UploadFormat::Grid => {
                MapSource::Grid { grid: self.grid.ok_or_else(|| E::missing_field("grid"))? }
            }
        };
        Ok(MapUpload { name, source })
    }
}

/// Reads an upload body key by key into [`UploadFields`].
struct UploadVisitor;

impl<'de> Visitor<'de> for UploadVisitor {
    type Value = MapUpload;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a map upload: an object with `name`, `format` and the format's fields")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<MapUpload, A::Error> {
        let mut fields = UploadFields::default();
        while let Some(key) = map.next_key::<UploadKey>()? {
            match key {
                UploadKey::Name => set_once(&mut fields.name, "name", map.next_value()?)?,
                UploadKey::Format => set_once(&mut fields.format, "format", map.next_value()?)?,
                UploadKey::Yaml => set_once(&mut fields.yaml, "yaml", map.next_value()?)?,
                UploadKey::Image => set_once(&mut fields.image, "image", map.next_value()?)?,
                UploadKey::Text => set_once(&mut fields.text, "text", map.next_value()?)?,
                UploadKey::Resolution => set_once(&mut fields.resolution, "resolution", map.next_value()?)?,
                UploadKey::Grid => set_once(&mut fields.grid, "grid", map.next_value()?)?,
            }
        }
        fields.finish()
    }
}

impl<'de> Deserialize<'de> for MapUpload {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_map(UploadVisitor)
    }
}
