# The sgnav nodes. A StatefulSet, not a Deployment, for two reasons:
# - the proxy places sessions on the hash ring by pod ordinal (haproxy.cfg), so every proxy
#   replica sends a session to the same pod, and a restarted pod gets its sessions back;
# - the node's name in the store (storage.node_id) is the pod's name, which a StatefulSet
#   keeps across restarts: a node that restarts under its old name takes its sessions back
#   at once, instead of waiting for their leases to run out.
# No volumes are claimed: sessions live in PostgreSQL.
apiVersion: v1
kind: Service
metadata:
  name: sgnav-nodes
  labels:
    app.kubernetes.io/name: sgnav
    app.kubernetes.io/component: node
spec:
  # Headless: one DNS name per ready pod (sgnav-0.sgnav-nodes.<namespace>.svc...), which
  # the proxy resolves.
  clusterIP: None
  selector:
    app.kubernetes.io/name: sgnav
    app.kubernetes.io/component: node
  ports:
    - name: http
      port: 8080
      targetPort: http
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: sgnav
  labels:
    app.kubernetes.io/name: sgnav
    app.kubernetes.io/component: node
spec:
  serviceName: sgnav-nodes
  replicas: 3
  # Start and stop pods together; rolling updates still replace one pod at a time.
  podManagementPolicy: Parallel
  selector:
    matchLabels:
      app.kubernetes.io/name: sgnav
      app.kubernetes.io/component: node
  template:
    metadata:
      labels:
        app.kubernetes.io/name: sgnav
        app.kubernetes.io/component: node
    spec:
      automountServiceAccountToken: false
      # No SERVICE_HOST/PORT variables: sgnav reads every SGNAV__* variable as configuration.
      enableServiceLinks: false
      # preStop sleep (5 s) + server.shutdown_grace_s for requests (10 s) + as long again
      # for the session actors (10 s), with room to spare.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: sgnav
              app.kubernetes.io/component: node
      containers:
        - name: sgnav
          image: sgnav
          args: ["serve", "--config", "/etc/sgnav/sgnav.toml"]
          ports:
            - name: http
              containerPort: 8080
          env:
            - name: SGNAV__STORAGE__NODE_ID
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            - name: SGNAV__STORAGE__URL
              valueFrom:
                secretKeyRef:
                  name: sgnav
                  key: storage-url
          volumeMounts:
            - name: config
              mountPath: /etc/sgnav/sgnav.toml
              subPath: sgnav.toml
              readOnly: true
            - name: keys
              mountPath: /etc/sgnav/keys
              readOnly: true
          # Start-up connects to the store and migrates its schema before it answers.
          startupProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 2
            failureThreshold: 30
          # Liveness asks only the process (not the store), so a database outage does not
          # restart the pods.
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          # Not ready while draining or while the store does not answer.
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            timeoutSeconds: 2
            failureThreshold: 2
          lifecycle:
            # Deleting the pod takes it out of the headless Service's DNS; the sleep lets
            # the proxies see that before SIGTERM starts the drain (after which /readyz
            # answers 503 and new frames get 503 draining).
            preStop:
              exec:
                command: ["sleep", "5"]
          # sized from: see deploy/README.md "Sizing"
          resources:
            requests:
              cpu: "1"
              memory: 512Mi
            limits:
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            # sgnav writes no files when its store is PostgreSQL, so nothing is writable.
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
      volumes:
        - name: config
          configMap:
            name: sgnav-config
        - name: keys
          secret:
            secretName: sgnav
            items:
              - key: keys.toml
                path: keys.toml
            defaultMode: 0440
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: sgnav
  labels:
    app.kubernetes.io/name: sgnav
    app.kubernetes.io/component: node
spec:
  # Voluntary evictions (node drains, upgrades) take one sgnav node at a time.
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: sgnav
      app.kubernetes.io/component: node
