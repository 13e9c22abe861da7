// Opens Rerun's web viewer at argv[2] in headless Chromium (WebGL through
// SwiftShader: no GPU or display needed) and writes a screenshot to
// argv[3] once the recording has loaded. Used by make.sh.
const { chromium } = require('playwright-core');

(async () => {
  const [url, out] = process.argv.slice(2);
  const settle = Number(process.env.SETTLE_MS || 30000);
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    headless: true,
    args: [
      '--no-sandbox', '--no-first-run', '--disable-quic',
      '--disable-background-networking', '--disable-component-update',
      '--disable-sync', '--use-angle=swiftshader',
      '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist',
    ],
  });
  const page = await browser.newPage({ viewport: { width: 1600, height: 1000 } });
  page.on('pageerror', (e) => console.error('page error:', e.message));
  await page.goto(url);
  // The viewer is a wasm app drawing into one canvas: wait for the canvas,
  // then give it time to stream the recording and lay the views out.
  await page.waitForSelector('canvas', { timeout: 60000 });
  await page.waitForTimeout(settle);
  await page.screenshot({ path: out });
  await browser.close();
})().catch((e) => { console.error(e); process.exit(1); });
