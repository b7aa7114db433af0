/* Embree's side of `cargo xtask bench rays --embree EXE`.
 *
 * Build (Debian/Ubuntu: `apt-get install libembree-dev`):
 *   cc -O2 -o target/embree_rays xtask/scripts/embree_rays.c -lembree3
 *
 * Usage: embree_rays TRIS RAYS
 *   TRIS: u32 count, then count × 9 f32 (three vertices per triangle)
 *   RAYS: u32 count, then count × 6 f32 (origin, direction)
 * Prints one JSON line: build seconds (all threads), then closest-hit and
 * any-hit Mrays/s on the calling thread (best of three), hit counts.
 * The scene is built in robust mode, with Embree's default quality. */
#include <embree3/rtcore.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static float *read_floats(const char *path, uint32_t per, uint32_t *count) {
    FILE *f = fopen(path, "rb");
    if (!f || fread(count, 4, 1, f) != 1) {
        fprintf(stderr, "embree_rays: cannot read %s\n", path);
        exit(2);
    }
    float *data = malloc((size_t)*count * per * sizeof(float));
    if (!data || fread(data, sizeof(float) * per, *count, f) != *count) {
        fprintf(stderr, "embree_rays: %s is short\n", path);
        exit(2);
    }
    fclose(f);
    return data;
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: embree_rays TRIS RAYS\n");
        return 2;
    }
    uint32_t nt, nr;
    float *tris = read_floats(argv[1], 9, &nt);
    float *rays = read_floats(argv[2], 6, &nr);

    RTCDevice dev = rtcNewDevice(NULL);
    RTCScene scene = rtcNewScene(dev);
    rtcSetSceneFlags(scene, RTC_SCENE_FLAG_ROBUST);
    RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
    float *v = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), (size_t)nt * 3);
    unsigned *idx = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), nt);
    for (size_t i = 0; i < (size_t)nt * 9; i++) v[i] = tris[i];
    for (size_t i = 0; i < (size_t)nt * 3; i++) idx[i] = (unsigned)i;
    rtcCommitGeometry(g);
    rtcAttachGeometry(scene, g);
    rtcReleaseGeometry(g);
    double t0 = now();
    rtcCommitScene(scene);
    double build = now() - t0;

    struct RTCIntersectContext ctx;
    double closest = 0, any = 0;
    long hits = 0, occluded = 0;
    for (int rep = 0; rep < 3; rep++) {
        rtcInitIntersectContext(&ctx);
        hits = 0;
        t0 = now();
        for (uint32_t i = 0; i < nr; i++) {
            const float *r = rays + (size_t)i * 6;
            struct RTCRayHit rh;
            rh.ray.org_x = r[0], rh.ray.org_y = r[1], rh.ray.org_z = r[2];
            rh.ray.dir_x = r[3], rh.ray.dir_y = r[4], rh.ray.dir_z = r[5];
            rh.ray.tnear = 0.0f, rh.ray.tfar = INFINITY, rh.ray.time = 0.0f;
            rh.ray.mask = 0xFFFFFFFF, rh.ray.id = 0, rh.ray.flags = 0;
            rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
            rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
            rtcIntersect1(scene, &ctx, &rh);
            hits += rh.hit.geomID != RTC_INVALID_GEOMETRY_ID;
        }
        double c = nr / (now() - t0) / 1e6;
        if (c > closest) closest = c;
        occluded = 0;
        t0 = now();
        for (uint32_t i = 0; i < nr; i++) {
            const float *r = rays + (size_t)i * 6;
            struct RTCRay ray;
            ray.org_x = r[0], ray.org_y = r[1], ray.org_z = r[2];
            ray.dir_x = r[3], ray.dir_y = r[4], ray.dir_z = r[5];
            ray.tnear = 0.0f, ray.tfar = INFINITY, ray.time = 0.0f;
            ray.mask = 0xFFFFFFFF, ray.id = 0, ray.flags = 0;
            rtcOccluded1(scene, &ctx, &ray);
            occluded += ray.tfar == -INFINITY;
        }
        double a = nr / (now() - t0) / 1e6;
        if (a > any) any = a;
    }
    printf("{\"build_s\": %.4f, \"closest_mrays\": %.3f, \"any_mrays\": %.3f, \"hits\": %ld, \"occluded\": %ld}\n",
           build, closest, any, hits, occluded);
    rtcReleaseScene(scene);
    rtcReleaseDevice(dev);
    return 0;
}
