//! The materials table: physical properties by name, SI units.

use std::{collections::BTreeMap, path::Path};

use serde::{Deserialize, Serialize};

use super::ConfigError;

/// The built-in `config/materials.yaml`.
pub const BUILTIN_MATERIALS: &str = include_str!("../../config/materials.yaml");

/// How a material fails (paper, section 4.2.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Behaviour {
    /// Breaks with no visible plastic deformation: rendered as rigid fragments.
    Brittle,
    /// Deforms visibly before it breaks: the deformed shell is rendered.
    Ductile,
}

/// A material's physical properties.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Name (the table key; filled in on load).
    #[serde(skip_deserializing)]
    pub name: String,
    /// Mass density, kg/m^3.
    pub density: f64,
    /// Young's modulus, Pa.
    pub youngs_modulus: f64,
    /// Poisson's ratio, unitless, in [0, 0.5).
    pub poisson_ratio: f64,
    /// Tensile (or flexural) strength, Pa.
    pub tensile_strength: f64,
    /// Compressive strength, Pa.
    pub compressive_strength: f64,
    /// Mode-I fracture toughness K_IC, Pa*m^0.5.
    pub fracture_toughness: f64,
    /// Brittle or ductile.
    pub behaviour: Behaviour,
    /// Shell thickness used when a link gives none, m.
    pub default_thickness: f64,
    /// Display colour, RGBA in [0, 1].
    #[serde(default = "default_color")]
    pub color: [f32; 4],
}

fn default_color() -> [f32; 4] {
    [0.8, 0.8, 0.8, 1.0]
}

impl Material {
    /// Tensile failure strain: tensile strength over Young's modulus, unitless.
    pub fn tensile_failure_strain(&self) -> f64 {
        self.tensile_strength / self.youngs_modulus
    }

    /// Compressive failure strain (positive number), unitless.
    pub fn compressive_failure_strain(&self) -> f64 {
        self.compressive_strength / self.youngs_modulus
    }

    /// Longitudinal wave speed sqrt(E / rho), m/s.
    pub fn wave_speed(&self) -> f64 {
        (self.youngs_modulus / self.density).sqrt()
    }

    fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let positive = [
            ("density", self.density),
            ("youngs_modulus", self.youngs_modulus),
            ("tensile_strength", self.tensile_strength),
            ("compressive_strength", self.compressive_strength),
            ("fracture_toughness", self.fracture_toughness),
            ("default_thickness", self.default_thickness),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError::Invalid {
                    file: file.into(),
                    key: format!("{}.{key}", self.name),
                    message: format!("must be finite and positive, got {v}"),
                });
            }
        }
        if !(0.0..0.5).contains(&self.poisson_ratio) {
            return Err(ConfigError::Invalid {
                file: file.into(),
                key: format!("{}.poisson_ratio", self.name),
                message: format!("must be in [0, 0.5), got {}", self.poisson_ratio),
            });
        }
        Ok(())
    }
}

/// Materials by name.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Materials {
    by_name: BTreeMap<String, Material>,
}

/// Canonical form of a material name: lower case, `-` and spaces as `_`.
fn canonical(name: &str) -> String {
    name.trim().to_ascii_lowercase().replace(['-', ' '], "_")
}

impl Materials {
    /// The built-in table.
    pub fn builtin() -> Materials {
        let mut m = Materials::default();
        m.extend_from_str("built-in materials", BUILTIN_MATERIALS).expect("the built-in materials parse");
        m
    }

    /// Adds (or replaces) the materials in YAML `text`, named `file` in errors.
    pub fn extend_from_str(&mut self, file: &str, text: &str) -> Result<(), ConfigError> {
        let table: BTreeMap<String, Material> = serde_yaml_ng::from_str(text)
            .map_err(|e| ConfigError::Parse { file: file.into(), message: e.to_string() })?;
        for (name, mut mat) in table {
            mat.name = canonical(&name);
            mat.validate(file)?;
            self.by_name.insert(mat.name.clone(), mat);
        }
        Ok(())
    }

    /// Adds (or replaces) the materials in the YAML file at `path`.
    pub fn extend_from_file(&mut self, path: &Path) -> Result<(), ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| ConfigError::Read { path: path.to_path_buf(), source })?;
        self.extend_from_str(&path.display().to_string(), &text)
    }

    /// The material called `name` (case, `-` and spaces do not matter);
    /// `context` is appended to the error, e.g. `" for link 'vase'"`.
    pub fn get(&self, name: &str, context: &str) -> Result<&Material, ConfigError> {
        self.by_name.get(&canonical(name)).ok_or_else(|| ConfigError::UnknownMaterial {
            name: name.into(),
            context: context.into(),
            known: self.names().join(", "),
        })
    }

    /// All names, sorted.
    pub fn names(&self) -> Vec<String> {
        self.by_name.keys().cloned().collect()
    }

    /// All materials, by name.
    pub fn iter(&self) -> impl Iterator<Item = &Material> {
        self.by_name.values()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_has_the_required_materials() {
        let m = Materials::builtin();
        for n in ["porcelain", "soda-lime glass", "ceramic_tile", "ABS plastic", "acrylic", "aluminium"] {
            let mat = m.get(n, "").unwrap();
            assert!(mat.tensile_failure_strain() > 0.0 && mat.tensile_failure_strain() < 0.2);
        }
        assert_eq!(m.get("aluminium", "").unwrap().behaviour, Behaviour::Ductile);
        assert_eq!(m.get("soda_lime_glass", "").unwrap().behaviour, Behaviour::Brittle);
        let e = m.get("unobtainium", " for link 'x'").unwrap_err().to_string();
        assert!(e.contains("porcelain") && e.contains("link 'x'"), "{e}");
    }
}
