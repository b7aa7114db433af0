//! The renderer against what it must reproduce: the shader validates, the
//! baked colours come through unchanged, specular adds light where the
//! Blinn-Phong lobe says, radiance is the radiosity over π.

use lightbake::{BakedCamera, BakedLight, BakedMaterial, BakedMesh, BakedPrimitive, BakedScene, ToneMapping};
use render_gl11::{Lighting, Output, RenderError, Renderer, SpecularMode, View};

/// The process's renderer, or `None` where no adapter exists (see
/// [`render_gl11::expect_renderer`] for what CI expects).
pub fn renderer() -> Option<&'static Renderer> {
    static R: std::sync::OnceLock<Result<Renderer, RenderError>> = std::sync::OnceLock::new();
    render_gl11::expect_renderer(R.get_or_init(Renderer::new).as_ref())
}

/// A unit quad at z = 0 facing +z, colour `c` (display) and radiosity `b`.
fn quad(c: [f32; 3], b: [f32; 3], material: u32) -> BakedMesh {
    BakedMesh {
        name: "quad".into(),
        world_from_object: glam::Mat4::IDENTITY,
        positions: vec![[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]],
        normals: vec![[0.0, 0.0, 1.0]; 4],
        uvs: None,
        colors: vec![c; 4],
        radiosity: vec![b; 4],
        indices: vec![0, 1, 2, 0, 2, 3],
        primitives: vec![BakedPrimitive {
            material,
            first: 0,
            count: 6,
            light_map: None,
        }],
        light_map_uvs: None,
    }
}

fn scene(ks: f32) -> BakedScene {
    BakedScene {
        meshes: vec![quad([0.25, 0.5, 0.75], [1.0, 2.0, 3.0], 0)],
        materials: vec![BakedMaterial {
            name: "m".into(),
            specular: [ks; 3],
            shininess: 50.0,
            diffuse: [0.5; 3],
            base_texture: None,
            base_mean: [1.0; 3],
        }],
        lights: vec![BakedLight::Point {
            position: [0.0, 0.0, 2.0],
            intensity: [4.0; 3],
        }],
        cameras: vec![],
        tone_mapping: Some(ToneMapping { scale: 1.0, white: 4.0 }),
        textures: vec![],
        light_maps: vec![],
    }
}

fn view(specular: SpecularMode, output: Output) -> View {
    View {
        camera: BakedCamera {
            name: "front".into(),
            position: [0.0, 0.0, 3.0],
            target: [0.0, 0.0, 0.0],
            up: [0.0, 1.0, 0.0],
            fov_y: 0.9,
            znear: None,
            zfar: None,
        },
        width: 64,
        height: 48,
        specular,
        output,
        lighting: Lighting::Baked,
        wireframe: false,
        exposure: None,
    }
}

fn srgb(x: f32) -> u8 {
    let e = if x <= 0.0031308 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    };
    (e * 255.0).round() as u8
}

fn pixel(f: &render_gl11::Frame, x: u32, y: u32) -> [u8; 4] {
    let i = ((y * f.width + x) * 4) as usize;
    [f.rgba8[i], f.rgba8[i + 1], f.rgba8[i + 2], f.rgba8[i + 3]]
}

#[test]
fn the_shader_validates_with_naga() {
    render_gl11::validate_shader().unwrap();
}

#[test]
fn without_specular_the_baked_colour_is_the_pixel() {
    let Some(r) = renderer() else { return };
    let gpu = r.upload(&scene(0.5)).unwrap();
    let f = r.render(&gpu, &view(SpecularMode::Off, Output::Display)).unwrap();
    let want = [srgb(0.25), srgb(0.5), srgb(0.75), 255];
    let got = pixel(&f, 32, 24);
    assert!(
        got.iter().zip(want).all(|(a, b)| (*a as i32 - b as i32).abs() <= 1),
        "{got:?} against {want:?} on {}",
        r.adapter_name()
    );
    // Outside the quad: the black clear colour.
    assert_eq!(pixel(&f, 0, 0), [0, 0, 0, 255]);
}

#[test]
fn specular_adds_a_highlight_under_the_light_per_pixel_and_per_vertex() {
    let Some(r) = renderer() else { return };
    let gpu = r.upload(&scene(0.5)).unwrap();
    let off = r.render(&gpu, &view(SpecularMode::Off, Output::Display)).unwrap();
    let pix = r.render(&gpu, &view(SpecularMode::PerPixel, Output::Display)).unwrap();
    let vtx = r.render(&gpu, &view(SpecularMode::PerVertex, Output::Display)).unwrap();
    let sum = |p: [u8; 4]| p[0] as u32 + p[1] as u32 + p[2] as u32;
    // The light and the eye are on the quad's axis: the highlight is at the centre.
    assert!(sum(pix.rgba8_at(32, 24)) > sum(off.rgba8_at(32, 24)) + 30);
    // Per pixel it falls off towards the edge of the quad.
    assert!(sum(pix.rgba8_at(32, 24)) > sum(pix.rgba8_at(50, 24)) + 30);
    // Per vertex only the corners are lit (they are far off the lobe): the
    // centre stays near the plain colour, as in GL 1.1.
    assert!(sum(vtx.rgba8_at(32, 24)) < sum(pix.rgba8_at(32, 24)));
    // No specular colour, no change.
    let matte = r.upload(&scene(0.0)).unwrap();
    let m = r
        .render(&matte, &view(SpecularMode::PerPixel, Output::Display))
        .unwrap();
    assert_eq!(m.rgba8, off.rgba8);
}

#[test]
fn radiance_output_is_radiosity_over_pi() {
    let Some(r) = renderer() else { return };
    let gpu = r.upload(&scene(0.0)).unwrap();
    let f = r.render(&gpu, &view(SpecularMode::Off, Output::Radiance)).unwrap();
    let i = ((24 * f.width + 32) * 4) as usize;
    let got = &f.radiance[i..i + 3];
    for (g, b) in got.iter().zip([1.0f32, 2.0, 3.0]) {
        assert!((g - b / std::f32::consts::PI).abs() < 1e-5, "{got:?}");
    }
}

trait At {
    fn rgba8_at(&self, x: u32, y: u32) -> [u8; 4];
}

impl At for render_gl11::Frame {
    fn rgba8_at(&self, x: u32, y: u32) -> [u8; 4] {
        pixel(self, x, y)
    }
}

#[test]
fn plain_local_lighting_shows_the_lights_alone() {
    // A matte quad lit by a point light 2 above its centre: the radiance at
    // the centre is Kd / π · I / r², and the baked light is left out.
    let Some(r) = renderer() else { return };
    let gpu = r.upload(&scene(0.0)).unwrap();
    let mut v = view(SpecularMode::PerPixel, Output::Radiance);
    v.lighting = Lighting::Local;
    let f = r.render(&gpu, &v).unwrap();
    let i = ((24 * f.width + 32) * 4) as usize;
    let want = 0.5 / std::f32::consts::PI * 4.0 / 4.0;
    for g in &f.radiance[i..i + 3] {
        assert!((g - want).abs() < 2e-3 * want + 1e-4, "{g} against {want}");
    }
}

#[test]
fn auto_exposure_puts_the_log_average_at_middle_grey() {
    // Half the pixels at exitance 1, half at 4 (radiance over π), some
    // unlit: the log-average over the lit ones is 2, so the scale is 0.09.
    let mut px = Vec::new();
    for i in 0..100 {
        let l = if i % 2 == 0 { 1.0 } else { 4.0 } / std::f32::consts::PI;
        px.extend([l, l, l, 1.0]);
    }
    px.extend([0.0; 40]);
    let t = render_gl11::auto_exposure(&px).unwrap();
    assert!((t.scale - 0.09).abs() < 1e-4, "{t:?}");
    assert!((t.white - 4.0 * 0.09).abs() < 1e-3, "{t:?}");
    assert!(render_gl11::auto_exposure(&[0.0; 8]).is_none());
}

#[test]
fn an_environment_map_is_a_decal_over_the_lit_colour() {
    // A uniform environment, half covering (alpha 0.5): each pixel is the
    // mean of the lit colour and the environment's.
    let Some(r) = renderer() else { return };
    let env = lightbake::BakedTexture {
        name: "env".into(),
        width: 1,
        height: 1,
        rgba8: vec![255, 255, 255, 128],
    };
    let gpu = r.upload_with_environment(&scene(0.0), Some(&env)).unwrap();
    let f = r.render(&gpu, &view(SpecularMode::Off, Output::Display)).unwrap();
    let a = 128.0 / 255.0;
    let want = [0.25f32, 0.5, 0.75].map(|c| srgb(c * (1.0 - a) + a));
    let got = pixel(&f, 32, 24);
    for (g, w) in got.iter().zip(want) {
        assert!((*g as i32 - w as i32).abs() <= 2, "{got:?} against {want:?}");
    }
}

#[test]
fn the_portable_formats_render_the_native_frames() {
    // Rgba8Unorm with the shader's sRGB, and radiance as Rgba32Uint bits,
    // are what adapters without float or sRGB targets (GL on llvmpipe) get:
    // on an adapter that has both, they must give the same frames.
    let Some(native) = renderer() else { return };
    let portable = Renderer::new_with(render_gl11::FormatPolicy::Portable).unwrap();
    assert_eq!(portable.formats().radiance, wgpu::TextureFormat::Rgba32Uint);
    assert_eq!(portable.formats().display, wgpu::TextureFormat::Rgba8Unorm);
    for specular in [SpecularMode::Off, SpecularMode::PerVertex, SpecularMode::PerPixel] {
        let (a, b) = (
            native.upload(&scene(0.5)).unwrap(),
            portable.upload(&scene(0.5)).unwrap(),
        );
        let ra = native.render(&a, &view(specular, Output::Radiance)).unwrap();
        let rb = portable.render(&b, &view(specular, Output::Radiance)).unwrap();
        let differ = ra
            .radiance
            .iter()
            .zip(&rb.radiance)
            .filter(|(x, y)| x.to_bits() != y.to_bits());
        assert_eq!(differ.count(), 0, "{specular:?}: radiance bits differ");
        let da = native.render(&a, &view(specular, Output::Display)).unwrap();
        let db = portable.render(&b, &view(specular, Output::Display)).unwrap();
        let worst = da
            .rgba8
            .iter()
            .zip(&db.rgba8)
            .map(|(x, y)| x.abs_diff(*y))
            .max()
            .unwrap();
        assert!(worst <= 1, "{specular:?}: display colours differ by {worst} levels");
    }
}

#[test]
fn the_renderer_names_its_adapter_and_backend() {
    let Some(r) = renderer() else { return };
    let name = r.adapter_name();
    assert!(name.contains(&format!("{:?}", r.backend())), "{name}");
}
