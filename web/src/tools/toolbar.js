/**
 * @module tools/toolbar
 * The tool icons above the upper right of the map (paper II): zoom in, zoom out, fit, and the
 * click tools (query, ruler), of which at most one is active.  Map clicks go to the active
 * tool; with none active a click selects traverse locations.
 */

/** Factor of one zoom-in/zoom-out step. */
export const ZOOM_STEP = 2;

export class Toolbar {
  /**
   * @param {HTMLElement} element  The toolbar container.
   * @param {import('ol/Map.js').default} map
   * @param {number[]} extent      The site extent (for "fit").
   */
  constructor(element, map, extent) {
    this.element = element;
    this.map = map;
    /** @type {import('./tool.js').ClickTool | null} */
    this.active = null;
    /** @type {Map<string, {tool: import('./tool.js').ClickTool, button: HTMLButtonElement}>} */
    this.tools = new Map();
    const view = map.getView();
    /** @type {number | undefined} Where the running zoom animation ends. */
    let target;
    const zoomBy = (/** @type {number} */ f) => {
      const r = view.getAnimating() && target ? target : view.getResolution();
      if (r) {
        view.cancelAnimations();
        target = view.getConstrainedResolution(r / f);
        view.animate({ resolution: target, duration: 150 });
      }
    };
    this.addButton('zoom-in', '+', 'Zoom in', () => zoomBy(ZOOM_STEP));
    this.addButton('zoom-out', '−', 'Zoom out', () => zoomBy(1 / ZOOM_STEP));
    this.addButton('zoom-fit', '⤢', 'Zoom to the whole site', () =>
      view.fit(extent, { duration: 150 }));
  }

  /**
   * @param {string} id
   * @param {string} text
   * @param {string} title
   * @param {() => void} onClick
   * @returns {HTMLButtonElement}
   */
  addButton(id, text, title, onClick) {
    const b = document.createElement('button');
    b.type = 'button';
    b.id = `tool-${id}`;
    b.className = 'rm-tool';
    b.textContent = text;
    b.title = title;
    b.setAttribute('aria-label', title);
    b.addEventListener('click', onClick);
    this.element.append(b);
    return b;
  }

  /**
   * Register a click tool.
   * @param {import('./tool.js').ClickTool} tool
   */
  addTool(tool) {
    const button = this.addButton(tool.id, tool.icon, tool.title, () =>
      this.activate(this.active === tool ? null : tool));
    button.setAttribute('aria-pressed', 'false');
    this.tools.set(tool.id, { tool, button });
  }

  /**
   * Make `tool` the active click tool (null: none).
   * @param {import('./tool.js').ClickTool | null} tool
   */
  activate(tool) {
    if (this.active) {
      this.active.deactivate();
      this.tools.get(this.active.id)?.button.setAttribute('aria-pressed', 'false');
    }
    this.active = tool;
    if (tool) {
      tool.activate();
      this.tools.get(tool.id)?.button.setAttribute('aria-pressed', 'true');
    }
    this.map.getTargetElement()?.classList.toggle('rm-tool-active', !!tool);
  }

  /**
   * Give a map click to the active tool.
   * @param {number[]} coordinate
   * @returns {boolean} True when a tool took it.
   */
  click(coordinate) {
    if (!this.active) {
      return false;
    }
    this.active.click(coordinate);
    return true;
  }
}
