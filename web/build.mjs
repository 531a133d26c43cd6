// Bundle the front end for the Python package: `npm run build` (esbuild).
//
// Writes ../src/rovermap/server/static/ (package data of the wheel; git-ignored):
//   index.html                    web/index.html with the bundle's <link>/<script> put in
//   assets/main-<hash>.js(.map)   src/main.js and everything it imports (ol included),
//                                 one minified ES module with its source map
//   assets/ol-<hash>.css(.map)    OpenLayers' stylesheet, minified
//   assets/*.js.gz, *.css.gz      gzip of each, sent to browsers that accept it
// Content-hashed names: the server sends assets/ as immutable; index.html is revalidated.
// The folder is written beside its final place and swapped in at the end, so a failed build
// never leaves a half-written front end.
import * as esbuild from 'esbuild';
import { mkdir, readFile, rename, rm, writeFile } from 'node:fs/promises';
import { basename, dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import { gzipSync } from 'node:zlib';

const here = dirname(fileURLToPath(import.meta.url));
const dest = join(here, '..', 'src', 'rovermap', 'server', 'static');
const tmp = `${dest}.tmp-${process.pid}`;

/**
 * @param {string} html
 * @param {string} marker
 * @param {string} tag
 * @returns {string}
 */
function put(html, marker, tag) {
  const at = `<!-- rovermap:${marker} -->`;
  if (!html.includes(at)) throw new Error(`web/index.html: no ${at} placeholder`);
  return html.replace(at, tag);
}

async function main() {
  await rm(tmp, { recursive: true, force: true });
  await mkdir(join(tmp, 'assets'), { recursive: true });
  const result = await esbuild.build({
    absWorkingDir: here,
    entryPoints: { main: 'src/main.js', ol: 'node_modules/ol/ol.css' },
    bundle: true,
    format: 'esm',
    target: 'es2022',
    minify: true,
    sourcemap: true,
    legalComments: 'linked',
    entryNames: '[name]-[hash]',
    outdir: join(tmp, 'assets'),
    metafile: true,
    logLevel: 'warning',
  });
  /** @type {Record<string, string>} */
  const out = {};
  for (const [file, meta] of Object.entries(result.metafile.outputs)) {
    if (meta.entryPoint === 'src/main.js') out.js = basename(file);
    else if (file.endsWith('.css')) out.css = basename(file);
  }
  if (!out.js || !out.css) throw new Error('esbuild wrote no main bundle or stylesheet');
  for (const file of Object.keys(result.metafile.outputs)) {
    if (file.endsWith('.js') || file.endsWith('.css')) {
      const path = join(here, file);
      await writeFile(`${path}.gz`, gzipSync(await readFile(path), { level: 9 }));
    }
  }
  let html = await readFile(join(here, 'index.html'), 'utf8');
  html = put(html, 'css', `<link rel="stylesheet" href="/assets/${out.css}">`);
  html = put(html, 'js', `<script type="module" src="/assets/${out.js}"></script>`);
  await writeFile(join(tmp, 'index.html'), html);
  const old = `${dest}.old-${process.pid}`;
  await rm(old, { recursive: true, force: true });
  await rename(dest, old).catch(() => undefined);
  await rename(tmp, dest);
  await rm(old, { recursive: true, force: true });
  const sizes = Object.entries(result.metafile.outputs)
    .filter(([f]) => !f.endsWith('.map') && !f.endsWith('.txt'))
    .map(([f, m]) => `${basename(f)} ${(m.bytes / 1024).toFixed(0)} KiB`);
  console.log(`rovermap web build -> ${dest}: ${sizes.join(', ')}`);
}

main().catch(async (err) => {
  await rm(tmp, { recursive: true, force: true });
  console.error(`rovermap web build failed: ${err.message ?? err}`);
  process.exit(1);
});
